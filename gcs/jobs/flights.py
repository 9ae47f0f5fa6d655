"""``fm2gcs demo`` and ``fm2gcs fly``: plan a formation, create the run folder, fly it, record it, report it.

The paper's terrain is placed with its grid corner (cell (0, 0, 0), sea level) at
:data:`~gcs.flight.placement.DEFAULT_ORIGIN`, a few km south-west of PX4 SITL's default home in Zurich.
"""

from __future__ import annotations

import logging
import asyncio
import time
from dataclasses import replace
from pathlib import Path as FsPath

from gcs.flight.fly import CANCELLED
from gcs.flight.log import FlightLog
from gcs.flight.options import FlightOptions
from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start, terrain_function
from gcs.flight.run import fly_and_record, fly_on_sockets
from gcs.jobs.run_log import run_log
from gcs.protocol.geo import GeoPoint
from gcs.report.flight_report import FlightSummary, report_flight, write_plan_files
from gcs.vehicles.link import MavlinkSocket
from gcs.vehicles.tlog import TlogWriter
from planner.formation import FormationParams, FormationPlan, plan_formation
from planner.grid import Grid
from planner.scenarios import PAPER_GOAL_IJK, PAPER_START_IJK, case_params, paper_scenario

logger = logging.getLogger(__name__)

DEMO_SPEED = 8.0


def plan_case(case: str = "case2", goal_ijk=PAPER_GOAL_IJK, start_ijk=PAPER_START_IJK) -> FormationPlan:
    """The paper's case (flight level 7 for case 2) on the paper's terrain, fast engine."""
    sc = paper_scenario()
    return plan_formation(sc.grid, tuple(start_ijk), tuple(goal_ijk), case_params(case))


def start_run_folder(out, plan: FormationPlan, origin: GeoPoint, say) -> FsPath:
    """Say what was planned, create the run folder ``out`` and write the plan's files into it."""
    say(f"planned {len(plan.cycles)} cycles, {plan.trajectories[0].duration_s:.0f} s of flight, "
        f"in {plan.total_seconds:.1f} s")
    out = FsPath(out)
    out.mkdir(parents=True, exist_ok=True)
    write_plan_files(out, plan, origin)
    return out


def run_demo(out: FsPath, speed: float = DEMO_SPEED, goal_ijk=PAPER_GOAL_IJK, progress=None,
             opts: FlightOptions | None = None) -> tuple[FlightSummary, list[str]]:
    """The main job: plan Case 2, fly it on three simulated vehicles, write the run folder."""
    from sim.server import SimConfig, Simulator, VehiclePorts

    say = progress or logger.info
    t0 = time.monotonic()
    say("planning Case 2 (flight level 7) on the paper's terrain")
    plan = plan_case("case2", goal_ijk)  # a plan refused writes nothing
    out = start_run_folder(out, plan, DEFAULT_ORIGIN, say)
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    opts = opts or FlightOptions(time_scale=speed, rate_hz=40.0,
                                 safe_distance_m=plan.params.safe_distance_cells * plan.grid.cell_m)

    async def run() -> FlightLog:
        with TlogWriter(out / "flight.tlog") as tlog:
            # the GCS socket first, on a port the OS picks; the simulated vehicles send to it
            async with MavlinkSocket("udpin://127.0.0.1:0", tlog=tlog) as sock:
                cfg = SimConfig(homes, tuple(VehiclePorts(0, sock.local_port, None, None) for _ in homes), speed=speed,
                                preflight_s=2.0, terrain=terrain_function(plan, DEFAULT_ORIGIN))
                async with Simulator(cfg):
                    say(f"simulator: {len(homes)} vehicles at {speed:g}x on the paper's terrain, under the start")
                    return await fly_on_sockets([sock], len(homes), plan, DEFAULT_ORIGIN, opts, progress)

    with run_log(out):
        log = asyncio.run(run())
        return report_flight(out, log, plan, opts, [f"wall time {time.monotonic() - t0:.0f} s (simulator at {speed:g}x)"])


def run_fly(urls: list[str], out: FsPath, grid: Grid, start_ijk, goal_ijk, params: FormationParams,
            origin: GeoPoint = DEFAULT_ORIGIN, opts: FlightOptions = FlightOptions(),
            progress=None) -> tuple[FlightSummary, list[str]]:
    """``fm2gcs fly``: plan the formation over ``grid`` with its corner at ``origin``, fly it on the
    vehicles heard on ``urls`` (as many as the shape has), write the run folder."""
    say = progress or logger.info
    say(f"planning {params.shape.name} ({params.shape.n_vehicles} vehicles) from {tuple(start_ijk)} to {tuple(goal_ijk)}")
    plan = plan_formation(grid, tuple(start_ijk), tuple(goal_ijk), params)  # a plan refused writes nothing
    out = start_run_folder(out, plan, origin, say)
    opts = replace(opts, safe_distance_m=plan.params.safe_distance_cells * plan.grid.cell_m)
    log = FlightLog(plan.vehicle_names)
    with run_log(out):
        try:
            asyncio.run(fly_and_record(urls, len(plan.vehicle_names), plan, origin, opts, out, progress, log))
        except KeyboardInterrupt:
            # asyncio.run cancelled the flight, which held and landed everyone first: report what was flown
            log.aborted = log.aborted or CANCELLED
        return report_flight(out, log, plan, opts)
