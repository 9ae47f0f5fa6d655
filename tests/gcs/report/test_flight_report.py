"""The flight report from what was flown: no placeholder figures, one vehicle as well as many."""

import numpy as np

from gcs.flight.log import FlightLog
from gcs.flight.options import FlightOptions
from gcs.report.flight_report import report_flight, summarize
from planner.formation import FormationParams, plan_formation
from planner.grid import grid_from_heightmap
from planner.shapes import swarm


def _one_vehicle_plan():
    grid = grid_from_heightmap(np.full((30, 20), 15.0), 15.0, 12)
    params = FormationParams(swarm(1, 0.0))  # `--shape swarm:1,0`: one vehicle
    return plan_formation(grid, (3, 10, 5), (25, 10, 5), params)


def test_a_one_vehicle_flight_reports_without_a_separation(tmp_path):
    plan = _one_vehicle_plan()
    log = FlightLog(plan.vehicle_names, homes_z_m=np.array([15.0]))
    for k, p in enumerate(plan.trajectories[0].position_enu_m[::20]):
        log.record(float(k), p[None, :], p[None, :], True)
    log.end_states, log.landed_disarmed = ["landed and disarmed"], [True]
    summary, lines = report_flight(tmp_path, log, plan, FlightOptions())
    assert summary.ok and summary.min_separation_m is None and summary.max_tracking_error_m == 0.0
    assert any("not measured" in l for l in lines) and (tmp_path / "separation_tracking.png").stat().st_size > 0


def test_a_flight_that_never_reached_the_formation_reports_no_tracking_figures():
    plan = _one_vehicle_plan()
    log = FlightLog(plan.vehicle_names, aborted="vehicle 1 did not arm")
    s = summarize(log, plan)
    assert s.max_tracking_error_m is None and s.min_height_above_terrain_m is None and s.samples == 0 and not s.ok
