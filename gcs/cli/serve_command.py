"""``fm2gcs serve`` and ``fm2gcs worker``: the service and its planning workers on the bus, run until a signal."""

from __future__ import annotations

import argparse
import logging

from gcs.cli import arg_types as at
from gcs.errors import GcsError

logger = logging.getLogger(__name__)


def add_serve(sub, make_parser, broker_login) -> None:
    """The ``serve`` and ``worker`` sub-commands' options."""
    sv = make_parser(sub, "serve", "the ground-station service: the fleet on an MQTT bus, requests in, answers out",
              cmd_serve, "fm2gcs serve --config fleet.toml",
              "fm2gcs serve --fleet alpha --connect udpin://0.0.0.0:14550 --broker-host 127.0.0.1 --broker-port 1883",
              "mosquitto_sub -t 'fm2gcs/alpha/#' -v        # watch it")
    sv.add_argument("--config", default=None, type=at.in_file(1 * at.MIB, "configuration"), metavar="FILE.toml", help="the configuration (flags override it)")
    sv.add_argument("--fleet", default=None, help="the fleet's name: the topics' second level")
    sv.add_argument("--connect", action="append", default=None, metavar="URL", help="a MAVLink connection (repeatable)")
    broker_login(sv)
    sv.add_argument("--state-rate-hz", type=at.positive, default=None, metavar="HZ", help="vehicle states per second")
    sv.add_argument("--telemetry-only", action="store_true", help="publish, and refuse every command")
    sv.add_argument("--plan-processes", type=at.int_in(0, 64, "a number of processes"), default=None,
                    help="planning processes of its own (default 1); 0: plans go to fm2gcs worker processes")
    sv.add_argument("--plan-retry-s", type=at.positive, default=None, metavar="S",
                    help="a plan job with no worker's result by then is sent again (default 30)")
    sv.add_argument("--runs-dir", default=None, type=at.out_dir, metavar="DIR", help="where flights' run folders go (default runs)")
    sv.add_argument("--speed", type=at.positive, default=None, metavar="X",
                    help="the vehicles' time scale: 1 for real ones (default), the simulator's --speed")
    sv.add_argument("--endurance-s", type=at.positive, default=None, metavar="S",
                    help="the vehicles' flight time on a full battery (default 1200)")
    sv.add_argument("--rate", type=at.positive, default=None, metavar="HZ", help="a flight's setpoints per second (default 20)")
    sv.add_argument("--dem", default=None, type=at.in_file(8 * at.GIB, "elevation model"), metavar="FILE",
                    help="the ground of flights to a place (goal_geo; default: flat at the leader's home)")
    sv.add_argument("--zones", action="append", default=None, type=at.in_file(64 * at.MIB, "zones file"), metavar="FILE",
                    help="no-fly zones and fences of flights to a place, uploaded as the vehicles' fence (repeatable)")
    sv.add_argument("--cell-m", type=at.positive, default=None, metavar="M", help="their grid's cell (default 15)")
    wk = make_parser(sub, "worker", "a planning worker: takes plan jobs from a shared MQTT subscription",
              cmd_worker, "fm2gcs worker --fleet alpha --broker-host 10.0.0.5   # on any machine",
              "fm2gcs worker --fleet alpha --group planners --processes 2")
    wk.add_argument("--fleet", required=True)
    wk.add_argument("--group", default="planners", help="the shared subscription's group (default planners)")
    broker_login(wk)
    wk.add_argument("--processes", type=at.int_in(1, 64, "a number of processes"), default=1)
    wk.add_argument("--name", default="", help="how results name this worker (default host-pid)")


def cmd_serve(a: argparse.Namespace) -> int:
    """``fm2gcs serve``: run the service until SIGTERM or Ctrl-C, then say offline and exit 0."""
    from gcs.service.config import load_config
    from gcs.service.serve import serve

    cfg = load_config(a.config, {"fleet": a.fleet, "connections": a.connect, **_broker_overrides(a),
                                 "state_rate_hz": a.state_rate_hz,
                                 "obey_commands": False if a.telemetry_only else None,
                                 "plan_processes": a.plan_processes, "plan_retry_s": a.plan_retry_s,
                                 "runs_dir": a.runs_dir, "time_scale": a.speed, "setpoint_rate_hz": a.rate,
                                 "endurance_s": a.endurance_s, "dem": a.dem, "zones": a.zones, "map_cell_m": a.cell_m})
    try:  # checked at start (the configuration file's too), not at the first flight
        at.out_dir(cfg.runs_dir)
    except argparse.ArgumentTypeError as e:
        raise GcsError(f"runs_dir: {e}") from None
    check_service_ground(cfg)

    until_signal(serve(cfg), "service")
    return 0


def check_service_ground(cfg) -> None:
    """The service's ``dem`` and ``zones`` (from the options or its configuration file) readable, the zones
    valid: at start, not at the first flight to a place (GcsError, one line)."""
    from gcs.maps.dem import check_dem
    from gcs.maps.zones import load_zones

    for what, path, size in [("dem", cfg.dem, 8 * at.GIB)] * (cfg.dem is not None) + [("zones", z, 64 * at.MIB)
                                                                                      for z in cfg.zones]:
        try:
            at.in_file(size, what)(path)
        except argparse.ArgumentTypeError as e:
            raise GcsError(f"{what}: {e}") from None
    if cfg.dem is not None:
        check_dem(cfg.dem)
    for z in cfg.zones:
        load_zones(z)


def _broker_overrides(a: argparse.Namespace) -> dict:
    return {"broker_host": a.broker_host, "broker_port": a.broker_port, "broker_username": a.broker_username,
            "broker_password_file": a.broker_password_file, "broker_tls_ca_file": a.broker_tls_ca_file}


def until_signal(coro, what: str) -> None:
    """Run ``coro`` until SIGTERM or Ctrl-C cancels it; SIGUSR1 logs what every task is waiting for (to see
    why a service does not end, without stopping it)."""
    import asyncio
    import signal

    async def main() -> None:
        task = asyncio.current_task()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, task.cancel)
        loop.add_signal_handler(signal.SIGUSR1, _log_tasks)
        try:
            await coro
        except asyncio.CancelledError:
            logger.info("%s stopped by a signal", what)

    asyncio.run(main())


def _log_tasks() -> None:
    import asyncio
    import io

    for t in asyncio.all_tasks():
        stack = io.StringIO()
        t.print_stack(limit=8, file=stack)
        logger.warning("task %s waits:\n%s", t.get_name(), stack.getvalue().rstrip())


def cmd_worker(a: argparse.Namespace) -> int:
    """``fm2gcs worker``: plan jobs off the bus until SIGTERM or Ctrl-C."""
    import re

    from gcs.service.config import FLEET_PATTERN, load_config
    from gcs.service.workers import WorkerConfig, run_worker

    for name in ("fleet", "group"):
        if not re.match(FLEET_PATTERN, getattr(a, name)):
            raise GcsError(f"--{name} {getattr(a, name)!r}: letters, digits, _ and - only (one topic level)")
    broker = load_config(None, {"fleet": a.fleet, **_broker_overrides(a)}).broker
    until_signal(run_worker(WorkerConfig(a.fleet, a.group, broker, a.processes, a.name)), "worker")
    return 0
