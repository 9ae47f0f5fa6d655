"""Trajectories within the vehicles' limits, sample by sample, on the paper's Case 1 and Case 2."""

import numpy as np
import pytest

from planner.formation import plan_formation
from planner.formation_model import VehicleLimits
from planner.scenarios import PAPER_GOAL_IJK, PAPER_START_IJK, case_params, paper_scenario
from planner.trajectory import Trajectory, fit_to_limits


@pytest.fixture(scope="module", params=["case1", "case2"])
def case_plan(request):
    sc = paper_scenario()
    return plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, case_params(request.param))


def _speeds_and_accels(tr: Trajectory):
    """Finite differences of the samples themselves (not the trajectory's own velocities)."""
    dt = np.diff(tr.t_s)
    v = np.diff(tr.position_enu_m, axis=0) / dt[:, None]          # between samples
    a = np.diff(v, axis=0) / ((dt[1:] + dt[:-1]) / 2)[:, None]     # at inner samples
    return v, a


def test_every_sample_of_case_1_and_2_keeps_the_declared_limits(case_plan):
    lim = case_plan.params.limits
    for tr in case_plan.trajectories:
        v, a = _speeds_and_accels(tr)
        assert np.linalg.norm(v[:, :2], axis=1).max() <= lim.max_speed_mps * 1.01
        assert v[:, 2].max() <= lim.max_climb_mps * 1.01 and -v[:, 2].min() <= lim.max_descent_mps * 1.01
        assert np.linalg.norm(a[:, :2], axis=1).max() <= lim.max_accel_mps2 * 1.05
        assert a[:, 2].max() <= lim.max_accel_up_mps2 * 1.05 and -a[:, 2].min() <= lim.max_accel_down_mps2 * 1.05


def test_slowing_keeps_the_path_and_the_formation_in_step(case_plan):
    grid = case_plan.grid
    cycles = np.concatenate([[case_plan.initial_positions], case_plan.positions])  # (C + 1, n, 3)
    for i, tr in enumerate(case_plan.trajectories):
        ideal = grid.index_to_enu(cycles[:, i])
        # every sample lies near the polyline through the vehicle's cycle positions (smoothing cuts corners)
        d = np.min(np.linalg.norm(tr.position_enu_m[:, None, :] - ideal[None, :, :], axis=2), axis=1)
        assert d.max() < 2.0 * grid.cell_m
        assert np.allclose(tr.position_enu_m[-1], ideal[-1], atol=1.0)
    assert len({len(tr.t_s) for tr in case_plan.trajectories}) == 1  # one clock for all
    assert case_plan.slowdown >= 1.0


def test_tighter_limits_read_from_a_vehicle_slow_the_plan_more(case_plan):
    lim = VehicleLimits(max_speed_mps=6.0, max_accel_mps2=0.8, max_descent_mps=1.0)
    slower, k = fit_to_limits(case_plan.trajectories, lim)
    assert k > 1.0 and slower[0].t_s[-1] > case_plan.trajectories[0].t_s[-1]
    for tr in slower:
        v, a = _speeds_and_accels(tr)
        assert np.linalg.norm(v[:, :2], axis=1).max() <= 6.0 * 1.01 and -v[:, 2].min() <= 1.0 * 1.01
        assert np.linalg.norm(a[:, :2], axis=1).max() <= 0.8 * 1.05


def test_case_2_holds_every_vehicle_at_its_level():
    """The formation slows where a vehicle could not hold its level (PX4's descent is 1.5 m/s): on Case 2
    every vehicle within +-1 cell of the level for >= 90 % of the route, start and goal transitions
    excluded, at the cycles and along the trajectories sent; at the paper's constant speed they are not."""
    from planner.metrics import level_stats

    sc = paper_scenario()
    g = sc.grid
    for hold, least in ((True, 0.90), (False, None)):
        plan = plan_formation(g, PAPER_START_IJK, PAPER_GOAL_IJK, case_params("case2", hold_level=hold))
        level = plan.params.fm2.flight_level.level_cells
        cycles = np.concatenate([[plan.initial_positions], plan.positions])
        shares = [level_stats(g, cycles[:, i], level).share_within_1 for i in range(cycles.shape[1])]
        sent = [level_stats(g, g.enu_to_index(tr.position_enu_m), level).share_within_1 for tr in plan.trajectories]
        if least is not None:
            assert min(shares) >= least and min(sent) >= least, (shares, sent)
        else:
            assert min(shares) < 0.90  # what the slowing is for
