"""``fm2gcs demo`` and ``fm2gcs fly``: plan a formation, connect, preflight, create the run folder, fly
it, record it, report it.

Nothing is written and nothing armed until the preflight has passed (a refusal is one line, exit 2).
Ctrl-C, SIGTERM and SIGHUP cancel the flight the same way: every vehicle holds, then lands (or
returns), and the report says what was flown and how each vehicle ended.
"""

from __future__ import annotations

import asyncio
import json
import logging
import signal
import time
from contextlib import AsyncExitStack
from dataclasses import replace
from pathlib import Path as FsPath

from gcs.files.atomic import write_text
from gcs.flight.fly import cancelled, fly_formation
from gcs.flight.log import FlightLog
from gcs.flight.options import FlightOptions
from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start, terrain_function
from gcs.flight.planning_pool import plan_processes
from gcs.flight.preflight import Placement, PreflightOptions
from gcs.flight.stop import FlightStop
from gcs.flight.run import hear_vehicles, prepare_flight
from gcs.protocol.signing import SigningKey
from gcs.jobs.run_log import HeldLog, held_log, run_log
from gcs.protocol.geo import GeoPoint
from gcs.report.flight_report import FlightSummary, report_flight, write_plan_files
from gcs.vehicles.link import MavlinkSocket
from gcs.vehicles.tlog import TlogWriter
from planner.formation import FormationParams, FormationPlan, plan_formation
from planner.grid import Grid
from planner.scenarios import PAPER_GOAL_IJK, PAPER_START_IJK, case_params, paper_scenario

logger = logging.getLogger(__name__)

DEMO_SPEED = 12.0
#: The demo's simulated vehicles carry a battery for an hour of flight (Case 2 holding its level takes 32 min).
DEMO_ENDURANCE_S = 3600.0
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def plan_case(case: str = "case2", goal_ijk=PAPER_GOAL_IJK, start_ijk=PAPER_START_IJK,
              hold_level: bool = True) -> FormationPlan:
    """The paper's case (flight level 7 for case 2) on the paper's terrain, fast engine; ``hold_level``
    slows the formation where a vehicle could not hold the level (False: the paper's constant speed)."""
    sc = paper_scenario()
    return plan_formation(sc.grid, tuple(start_ijk), tuple(goal_ijk), case_params(case, hold_level=hold_level))


def start_run_folder(out, plan: FormationPlan, place: Placement) -> FsPath:
    """Create the run folder ``out`` and write the plan's files (and where it was placed) into it."""
    out = FsPath(out)
    out.mkdir(parents=True, exist_ok=True)
    write_plan_files(out, plan, place.origin)
    write_text(out / "placement.json", json.dumps({"how": place.how, "slowdown": plan.slowdown}, indent=2))
    return out


class _Run:
    """What one flight job has reached: filled in as it goes, read by the report whatever the ending."""

    def __init__(self, plan: FormationPlan, held: HeldLog | None = None) -> None:
        self.plan = plan
        self.held = held  # the job's records until its run folder exists
        self.log = FlightLog(plan.vehicle_names)
        self.out: FsPath | None = None
        self.stop = FlightStop()


def _signal_name(sig: int) -> str:
    return "Ctrl-C" if sig == signal.SIGINT else signal.Signals(sig).name


def _on_signals(run: _Run) -> list[int]:
    """Ctrl-C, SIGTERM and SIGHUP stop the flight (the main task, so the safe end runs); later ones say what
    the safe end waits for, and a third in quick succession abandons it (:class:`gcs.flight.stop.FlightStop`)."""
    loop = asyncio.get_running_loop()
    run.stop.flight_task = asyncio.current_task()
    installed = []
    for sig in SIGNALS:
        def stop(sig=sig) -> None:
            run.stop.ask(_signal_name(sig), operator_signal=True)
        try:
            loop.add_signal_handler(sig, stop)
            installed.append(sig)
        except (NotImplementedError, RuntimeError, ValueError):  # not the main thread, or no such signal here
            pass
    return installed


async def _fly_job(run: _Run, socks_urls: list[str] | None, socks: list[MavlinkSocket] | None, origin: GeoPoint | None,
                   anchor: int | None, opts: FlightOptions, checks: PreflightOptions, out: FsPath, tlog: TlogWriter,
                   progress=None, signing: SigningKey | None = None, fence=(), events=()) -> None:
    installed = _on_signals(run)
    try:
        async with AsyncExitStack() as stack:
            if socks is None:
                socks = [await stack.enter_async_context(MavlinkSocket(u, tlog=tlog, signing=signing)) for u in socks_urls]
            links = await hear_vehicles(socks, len(run.plan.vehicle_names))
            run.plan, place, spread = await prepare_flight(links, run.plan, origin, anchor, opts, checks, fence)
            # the preflight passed: from here on there is a run folder, and a report whatever happens
            run.out = start_run_folder(out, run.plan, place)
            tlog.attach(run.out / "flight.tlog")
            with run_log(run.out, mode="w", held=run.held):
                logger.info("preflight passed: plan placed with %s; %.0f s of formation flight", place.how,
                            run.plan.trajectories[0].duration_s)
                await fly_formation(links, run.plan, place.frame, opts, progress, run.log, events, stop=run.stop,
                                   spread=spread)
    finally:
        for sig in installed:
            asyncio.get_running_loop().remove_signal_handler(sig)


def _finish(run: _Run, opts: FlightOptions, extra: list[str] = ()) -> tuple[FlightSummary, list[str]]:
    with run_log(run.out):
        return report_flight(run.out, run.log, run.plan, opts, list(extra))


def _run_job(run: _Run, coro_factory, opts: FlightOptions, extra=lambda: []) -> tuple[FlightSummary, list[str]]:
    """Run the flight; whatever the ending after the preflight, report what was flown."""
    try:
        asyncio.run(coro_factory())
    except (KeyboardInterrupt, asyncio.CancelledError):
        # asyncio.run cancelled the flight, which held and landed everyone first: report what was flown
        if run.out is None:
            raise KeyboardInterrupt from None  # cancelled before anything flew: nothing to report
        run.log.aborted = run.log.aborted or cancelled(run.stop.cancelled_by)
    return _finish(run, opts, extra())


def run_fly(urls: list[str], out: FsPath, grid: Grid, start_ijk, goal_ijk, params: FormationParams,
            origin: GeoPoint | None = None, opts: FlightOptions = FlightOptions(), progress=None,
            anchor: int | None = None, checks: PreflightOptions = PreflightOptions(),
            signing: SigningKey | None = None, fence=(), events=()) -> tuple[FlightSummary, list[str]]:
    """``fm2gcs fly``: plan the formation over ``grid``, fly it on the vehicles heard on ``urls`` (as many
    as the shape has), the plan anchored at the vehicles (or its ENU frame at ``origin``: a georeferenced
    grid); write the run folder. With ``signing``, every packet is signed and only packets signed with that
    key are heard; a ``fence`` (fence mission items) is uploaded to every vehicle and verified first;
    ``events`` (:class:`gcs.flight.events.FlightEvent`) replan the formation in flight."""
    say = progress or logger.info
    with held_log() as held:
        say(f"planning {params.shape.name} ({params.shape.n_vehicles} vehicles) from {tuple(start_ijk)} to {tuple(goal_ijk)}")
        # on every core (nothing flies yet); a plan refused writes nothing
        plan = plan_formation(grid, tuple(start_ijk), tuple(goal_ijk), params, workers=plan_processes())
        say(f"planned {len(plan.cycles)} cycles, {plan.trajectories[0].duration_s:.0f} s of flight, in {plan.total_seconds:.1f} s")
        opts = replace(opts, safe_distance_m=plan.params.safe_distance_cells * plan.grid.cell_m)
        run = _Run(plan, held)
        tlog = TlogWriter(None)
        try:
            return _run_job(run, lambda: _fly_job(run, urls, None, origin, anchor, opts, checks, FsPath(out), tlog,
                                                  progress, signing, fence, events), opts)
        finally:
            tlog.close()


def run_demo(out: FsPath, speed: float = DEMO_SPEED, goal_ijk=PAPER_GOAL_IJK, progress=None,
             opts: FlightOptions | None = None, hold_level: bool = True) -> tuple[FlightSummary, list[str]]:
    """The main job: plan Case 2, fly it on three simulated vehicles standing under the starts (the
    paper's terrain placed at :data:`DEFAULT_ORIGIN`), write the run folder (its ``run.log`` from the
    planning on)."""
    with held_log() as held:
        return _demo(out, speed, goal_ijk, progress, opts, hold_level, held)


def _demo(out: FsPath, speed: float, goal_ijk, progress, opts: FlightOptions | None, hold_level: bool,
          held: HeldLog) -> tuple[FlightSummary, list[str]]:
    from sim.server import SimConfig, Simulator, VehiclePorts

    say = progress or logger.info
    t0 = time.monotonic()
    say("planning Case 2 (flight level 7) on the paper's terrain")
    plan = plan_case("case2", goal_ijk, hold_level=hold_level)  # a plan refused writes nothing
    say(f"planned {len(plan.cycles)} cycles, {plan.trajectories[0].duration_s:.0f} s of flight, in {plan.total_seconds:.1f} s")
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    opts = opts or FlightOptions(time_scale=speed, rate_hz=60.0)
    opts = replace(opts, safe_distance_m=plan.params.safe_distance_cells * plan.grid.cell_m)
    run = _Run(plan, held)
    tlog = TlogWriter(None)

    async def job() -> None:
        # the GCS socket first, on a port the OS picks; the simulated vehicles send to it
        async with MavlinkSocket("udpin://127.0.0.1:0", tlog=tlog) as sock:
            cfg = SimConfig(homes, tuple(VehiclePorts(0, sock.local_port, None, None) for _ in homes), speed=speed,
                            preflight_s=2.0, terrain=terrain_function(plan, DEFAULT_ORIGIN), battery_s=DEMO_ENDURANCE_S)
            async with Simulator(cfg):
                say(f"simulator: {len(homes)} vehicles at {speed:g}x on the paper's terrain, under the start")
                await _fly_job(run, None, [sock], DEFAULT_ORIGIN, None, opts, PreflightOptions(endurance_s=DEMO_ENDURANCE_S),
                               FsPath(out), tlog, progress)

    try:
        return _run_job(run, job, opts, lambda: [f"wall time {time.monotonic() - t0:.0f} s (simulator at {speed:g}x)"])
    finally:
        tlog.close()
