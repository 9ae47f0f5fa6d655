"""``fm2gcs``: the command line, a thin layer over the library.

Bad input ends in one line on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path as FsPath

from gcs.errors import GcsError
from planner.errors import PlanningError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _triple(text: str) -> tuple[int, int, int]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected i,j,k (three integers), got {text!r}")
    try:
        return tuple(int(p) for p in parts)  # type: ignore[return-value]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected i,j,k (three integers), got {text!r}") from None


def _add_fm2_options(p: argparse.ArgumentParser) -> None:
    from planner.fm2 import DEFAULT_SATURATION_M, FlightLevel

    d = FlightLevel(7)
    p.add_argument("--flight-level", type=int, default=None, metavar="CELLS", help="Algorithm 1: hold CELLS above ground")
    p.add_argument("--p1", type=float, default=d.p1, help=f"exponent of the level cells (default {d.p1})")
    p.add_argument("--p2", type=float, default=d.p2, help=f"exponent of the other cells (default {d.p2})")
    p.add_argument("--band", type=int, default=d.band_cells, help=f"level band half-width in cells (default {d.band_cells})")
    p.add_argument("--w-max", type=float, default=d.w_max, help=f"headroom: W scaled into [0, w_max] (default {d.w_max})")
    p.add_argument("--paper-literal", action="store_true", help="Algorithm 1 exactly as printed: p1=1, p2=0.5, one layer, no headroom")
    p.add_argument("--alpha", type=float, default=1.0, help="adjustment exponent of W (default 1)")
    p.add_argument("--saturation-m", type=float, default=DEFAULT_SATURATION_M,
                   help=f"distance beyond which the speed is full (default {DEFAULT_SATURATION_M:g} m; 0 for none)")


def _fm2_params(a: argparse.Namespace):
    from planner.fm2 import FlightLevel, FM2Params

    level = None
    if a.flight_level is not None:
        level = FlightLevel.paper_literal(a.flight_level) if a.paper_literal else FlightLevel(a.flight_level, a.p1, a.p2, a.band, a.w_max)
    if a.saturation_m is not None and a.saturation_m == 0:
        sat = None
    else:
        sat = a.saturation_m
    return FM2Params(alpha=a.alpha, saturation_m=sat, flight_level=level)


def cmd_plan(a: argparse.Namespace) -> int:
    """``fm2gcs plan``."""
    from gcs.report.plan_report import run_plan_job, scenario_by_name

    from gcs.report.plan_report import scenario_from_files

    params = _fm2_params(a)
    params.validate()
    if a.grid or a.heightmap:
        scenario = scenario_from_files(a.grid, a.heightmap, a.cell_m, a.nz, a.start, a.goal)
    else:
        scenario = scenario_by_name(a.scenario)
    res = run_plan_job(scenario, params, FsPath(a.out), a.start, a.goal)
    m = res.metrics
    print(f"path {m.length_m:.0f} m, {m.points} points; least clearance {m.min_clearance_m:.1f} m; "
          f"largest turn {m.max_turn_rad_per_m * 1000:.1f} mrad/m")
    if m.level:
        lv = m.level
        print(f"flight level {lv.level_cells}: mean {lv.mean_cells:.2f} cells above ground, worst {lv.worst_cells:.2f} cells off, "
              f"{lv.share_within_1 * 100:.0f}% within +-1 cell (transitions excluded; {lv.share_within_1_whole * 100:.0f}% of the whole path)")
    print(f"wrote {len(res.files)} files to {a.out}")
    return 0


def cmd_bench(a: argparse.Namespace) -> int:
    """``fm2gcs bench``."""
    from gcs.cli import bench

    runner = bench.BENCHES[a.what]
    result = runner(a)
    if a.json:
        print(json.dumps(result, indent=2))
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _latlonalt(text: str):
    from gcs.protocol.geo import GeoPoint

    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT_AMSL_M, got {text!r}") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        raise argparse.ArgumentTypeError(f"latitude or longitude out of range in {text!r}")
    return GeoPoint(lat, lon, alt)


def cmd_sim(a: argparse.Namespace) -> int:
    """``fm2gcs sim``: run N PX4-like vehicles on PX4 SITL's ports until Ctrl-C."""
    import asyncio

    from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts, line_of_homes, sitl_ports

    if a.vehicles < 1:
        raise GcsError(f"--vehicles must be at least 1, got {a.vehicles}")
    home = a.home or DEFAULT_HOME
    ports = []
    for i in range(a.vehicles):
        p = sitl_ports(i)
        ports.append(VehiclePorts(a.gcs_port_base + i if a.gcs_port_base else p.gcs_local, a.gcs_remote or p.gcs_remote,
                                  a.api_port_base + i if a.api_port_base else p.api_local,
                                  a.api_remote_base + i if a.api_remote_base else p.api_remote))
    cfg = SimConfig(line_of_homes(a.vehicles, home, a.spacing), tuple(ports), speed=a.speed, preflight_s=a.preflight_s)

    async def run():
        async with Simulator(cfg) as sim:
            for spec in a.fault or []:
                idx, link, kv = _fault_spec(spec)
                sim.set_faults(idx, link, **kv)
            for v, p in zip(sim.vehicles, cfg.ports):
                print(f"vehicle {v.ap.system_id}: GCS link udp {p.gcs_local} -> {p.gcs_remote}, API link udp "
                      f"{p.api_local} -> {p.api_remote}, home {v.ap.home.lat_deg:.6f},{v.ap.home.lon_deg:.6f},"
                      f"{v.ap.home.alt_amsl_m:.1f}", flush=True)
            print(f"{len(sim.vehicles)} vehicles running at {a.speed:g}x; Ctrl-C stops", flush=True)
            await asyncio.Event().wait()

    try:
        asyncio.run(run())
    except OSError as e:
        raise GcsError(f"cannot open the simulator's sockets: {e}") from None
    return 0


def _fault_spec(spec: str):
    """``I:LINK:key=value,...`` (vehicle index from 0, link gcs or api)."""
    try:
        idx, link, kvs = spec.split(":", 2)
        kv = {}
        for item in kvs.split(","):
            k, v = item.split("=")
            kv[k] = (v.lower() in ("1", "true", "yes")) if k == "cut" else float(v)
        return int(idx), link, kv
    except ValueError:
        raise GcsError(f"bad --fault {spec!r}: expected I:LINK:loss=0.1,delay_s=0.2,duplicate=0.05,cut=0") from None


def cmd_replay(a: argparse.Namespace) -> int:
    """``fm2gcs replay``: summary and PNG plots of a tlog."""
    from gcs.report.replay_report import write_replay_report

    out = FsPath(a.out) if a.out else FsPath(a.file).with_suffix("")
    for line in write_replay_report(FsPath(a.file), out):
        print(line)
    print(f"plots in {out}")
    return 0


def cmd_status(a: argparse.Namespace) -> int:
    """``fm2gcs status URL``."""
    from gcs.cli.vehicle import status

    return status(a.url, a.sysid, a.duration, connect_timeout_s=a.connect_timeout)


def cmd_mission(a: argparse.Namespace) -> int:
    """``fm2gcs mission upload|download``."""
    from gcs.cli.vehicle import download_plan, upload_plan

    if a.action == "upload":
        lines = upload_plan(FsPath(a.file), a.to, a.sysid, a.connect_timeout)
    else:
        lines = download_plan(getattr(a, "from"), FsPath(a.file), a.sysid, a.connect_timeout)
    for line in lines:
        print(line)
    return 0


def cmd_reproduce(a: argparse.Namespace) -> int:
    """``fm2gcs reproduce case1|case2 --out DIR``."""
    from gcs.report.formation_report import reproduce

    out = FsPath(a.out)
    rep = reproduce(a.case, out, progress=lambda m: print(f"... {m}", file=sys.stderr, flush=True))
    for line in rep.lines:
        print(line)
    print(f"figures, table.md, metrics.json and trajectories.csv in {out}")
    return 0


def _say(msg: str) -> None:
    print(f"[{__import__('time').strftime('%H:%M:%S')}] {msg}", flush=True)


def cmd_demo(a: argparse.Namespace) -> int:
    """``fm2gcs demo``: the main job."""
    from gcs.jobs.flights import run_demo
    from planner.scenarios import PAPER_GOAL_IJK

    summary, lines = run_demo(FsPath(a.out), a.speed, a.goal or PAPER_GOAL_IJK, _say)
    for line in lines:
        print(line)
    return 0 if summary.ok else 1


def cmd_fly(a: argparse.Namespace) -> int:
    """``fm2gcs fly``: fly a planned formation on any MAVLink vehicles."""
    from gcs.flight.fly import CANCELLED
    from gcs.flight.options import AbortAction, FlightOptions, FlyMode
    from gcs.flight.placement import DEFAULT_ORIGIN
    from gcs.jobs.flights import run_fly
    from gcs.report.plan_report import scenario_from_files
    from gcs.files.shape_spec import parse_shape
    from planner.fm2 import FlightLevel, FM2Params
    from planner.formation import FormationParams
    from planner.scenarios import PAPER_FLIGHT_LEVEL_CELLS, PAPER_GOAL_IJK, PAPER_START_IJK, paper_scenario

    if a.grid or a.heightmap:
        sc = scenario_from_files(a.grid, a.heightmap, a.cell_m, a.nz, a.start, a.goal)
        level = a.flight_level
    else:
        sc = paper_scenario()
        level = a.flight_level if a.flight_level is not None else (PAPER_FLIGHT_LEVEL_CELLS if a.case == "case2" else None)
    fm2 = FM2Params(flight_level=FlightLevel(level)) if level else FM2Params()
    params = FormationParams(parse_shape(a.shape, sc.grid.cell_m), fm2=fm2)
    opts = FlightOptions(FlyMode(a.mode), a.rate, a.speed, abort_action=AbortAction(a.on_abort))
    summary, lines = run_fly(a.connect, FsPath(a.out), sc.grid, a.start or PAPER_START_IJK, a.goal or PAPER_GOAL_IJK,
                             params, a.origin or DEFAULT_ORIGIN, opts, _say)
    for line in lines:
        print(line)
    if summary.aborted == CANCELLED:
        return EXIT_INTERRUPTED
    return 0 if summary.ok else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    from gcs.files.shape_spec import SHAPE_HELP

    ap = _OneLineParser(prog="fm2gcs", description="FM² formation planning and a PX4 ground station.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)

    p = sub.add_parser("plan", help="plan an FM² path and write path, metrics, grid and figures")
    p.add_argument("--scenario", default="paper", help="built-in scenario: paper or paper-x2")
    p.add_argument("--start", type=_triple, default=None, metavar="I,J,K")
    p.add_argument("--goal", type=_triple, default=None, metavar="I,J,K")
    p.add_argument("--grid", default=None, metavar="FILE.npz", help="replan over a grid.npz written by an earlier plan")
    p.add_argument("--heightmap", default=None, metavar="FILE.npy", help="ground heights in metres, float (nx, ny)")
    p.add_argument("--cell-m", type=float, default=None, help="cell size for --heightmap")
    p.add_argument("--nz", type=int, default=None, help="layers for --heightmap")
    p.add_argument("--out", required=True, metavar="DIR")
    _add_fm2_options(p)
    p.set_defaults(func=cmd_plan)

    s = sub.add_parser("sim", help="run PX4-like simulated vehicles on PX4 SITL's UDP ports")
    s.add_argument("--vehicles", type=int, default=1)
    s.add_argument("--home", type=_latlonalt, default=None, metavar="LAT,LON,ALT", help="first vehicle's home (AMSL)")
    s.add_argument("--spacing", type=float, default=5.0, metavar="M", help="homes this far apart, eastward")
    s.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second")
    s.add_argument("--preflight-s", type=float, default=3.0, help="seconds before pre-arm checks pass")
    s.add_argument("--gcs-port-base", type=int, default=0, help="GCS link listen port of vehicle 0 (default 18570)")
    s.add_argument("--gcs-remote", type=int, default=0, help="GCS link destination port (default 14550)")
    s.add_argument("--api-port-base", type=int, default=0, help="API link listen port of vehicle 0 (default 14580)")
    s.add_argument("--api-remote-base", type=int, default=0, help="API link destination port of vehicle 0 (default 14540)")
    s.add_argument("--fault", action="append", metavar="I:LINK:k=v,...", help="inject faults, e.g. 0:gcs:loss=0.2,delay_s=0.1")
    s.set_defaults(func=cmd_sim)

    r = sub.add_parser("replay", help="summary and plots (track, altitude, modes) of a .tlog")
    r.add_argument("file", metavar="FILE.tlog")
    r.add_argument("--out", default=None, metavar="DIR", help="where the PNGs go (default: beside the log)")
    r.set_defaults(func=cmd_replay)

    dm = sub.add_parser("demo", help="the main job: plan Case 2 and fly it on 3 simulated vehicles, with a report")
    dm.add_argument("--out", default="runs/demo", metavar="DIR")
    dm.add_argument("--speed", type=float, default=8.0, help="simulator speed-up (default 8x)")
    dm.add_argument("--goal", type=_triple, default=None, metavar="I,J,K", help="a nearer goal for a shorter flight")
    dm.set_defaults(func=cmd_demo)

    fl = sub.add_parser("fly", help="fly a planned formation on MAVLink vehicles (simulator or PX4 SITL)")
    fl.add_argument("--connect", action="append", required=True, metavar="URL",
                    help="connection string; repeat per socket (udpin://0.0.0.0:14550 hears every SITL instance)")
    fl.add_argument("--case", choices=["case1", "case2"], default="case2",
                    help="on the paper's terrain: case2 holds the flight level 7, case1 none")
    fl.add_argument("--grid", default=None, metavar="FILE.npz", help="terrain: a grid.npz written by fm2gcs plan")
    fl.add_argument("--heightmap", default=None, metavar="FILE.npy", help="terrain: ground heights in metres (nx, ny)")
    fl.add_argument("--cell-m", type=float, default=None, help="cell size for --heightmap")
    fl.add_argument("--nz", type=int, default=None, help="layers for --heightmap")
    fl.add_argument("--flight-level", type=int, default=None, metavar="CELLS", help="hold CELLS above the ground")
    fl.add_argument("--shape", default="triangle", metavar="SPEC", help=f"the formation: {SHAPE_HELP}")
    fl.add_argument("--start", type=_triple, default=None, metavar="I,J,K", help="the leader's start (default the paper's)")
    fl.add_argument("--goal", type=_triple, default=None, metavar="I,J,K", help="the leader's goal (default the paper's)")
    fl.add_argument("--origin", type=_latlonalt, default=None, metavar="LAT,LON,ALT",
                    help="where the grid's corner cell (0,0,0) is (default: the demo's)")
    fl.add_argument("--mode", choices=["offboard", "mission"], default="offboard")
    fl.add_argument("--rate", type=float, default=20.0, help="setpoint rate in Hz (offboard)")
    fl.add_argument("--speed", type=float, default=1.0, help="the vehicles' time scale (SITL speed factor)")
    fl.add_argument("--on-abort", choices=["land", "return"], default="land")
    fl.add_argument("--out", default="runs/fly", metavar="DIR")
    fl.set_defaults(func=cmd_fly)

    rp = sub.add_parser("reproduce", help="the paper's formation cases: figures 8-11 and Table 1, both engines")
    rp.add_argument("case", choices=["case1", "case2"])
    rp.add_argument("--out", required=True, metavar="DIR")
    rp.set_defaults(func=cmd_reproduce)

    st = sub.add_parser("status", help="live one-screen view of a vehicle")
    st.add_argument("url", help="connection: udpin://0.0.0.0:14550 (listen) or udpout://127.0.0.1:18570 (send to)")
    st.add_argument("--sysid", type=int, default=None, help="which vehicle (default: the first heard)")
    st.add_argument("--connect-timeout", type=float, default=10.0, metavar="S", help="wait S seconds for a heartbeat")
    st.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    st.set_defaults(func=cmd_status)

    m = sub.add_parser("mission", help="upload or download a QGroundControl .plan (mission, fence, rally)")
    msub = m.add_subparsers(dest="action", required=True, parser_class=_OneLineParser)
    up = msub.add_parser("upload", help="upload FILE.plan, each part verified by a download")
    up.add_argument("file", metavar="FILE.plan")
    up.add_argument("--to", required=True, metavar="URL")
    down = msub.add_parser("download", help="download a vehicle's plan into FILE.plan")
    down.add_argument("file", metavar="FILE.plan")
    down.add_argument("--from", required=True, metavar="URL")
    for q in (up, down):
        q.add_argument("--sysid", type=int, default=None, help="which vehicle (default: the first heard)")
        q.add_argument("--connect-timeout", type=float, default=10.0, metavar="S", help="wait S seconds for a heartbeat")
    m.set_defaults(func=cmd_mission)

    from gcs.cli import bench

    b = sub.add_parser("bench", help="benchmarks that print ratios measured side by side")
    b.add_argument("what", choices=sorted(bench.BENCHES))
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--repeat", type=int, default=3, help="runs per measure; the best is kept")
    b.set_defaults(func=cmd_bench)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fm2gcs`` console script."""
    ap = build_parser()
    try:
        a = ap.parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed on one line
        return int(e.code or 0)
    try:
        return a.func(a)
    except (PlanningError, GcsError) as e:
        print(f"fm2gcs: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("fm2gcs: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
