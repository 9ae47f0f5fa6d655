"""Replanning from a formation in flight: the plan from its state, its first part, and the setpoints that
carry a vehicle into it (blend) or to a stop (brake), continuous and within the limits."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.jobs.flights import plan_case
from planner.formation_model import FormationNow, VehicleLimits
from planner.replan import blend_into, brake, replan_formation, sample
from planner.trajectory import Trajectory, limit_ratios

LIM = VehicleLimits()


def _line(speed: float, seconds: float = 60.0) -> Trajectory:
    t = np.arange(0.0, seconds, 0.1)
    p = np.c_[speed * t, np.zeros_like(t), np.full_like(t, 50.0)]
    return Trajectory(t, p, np.tile([speed, 0.0, 0.0], (len(t), 1)))


# a replan starts where the vehicle is flying: its setpoint a tracking error away, its velocity near the plan's
offsets = st.tuples(st.floats(-8, 8), st.floats(-8, 8), st.floats(-3, 3))
dvs = st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-0.5, 0.5))


@settings(max_examples=60, deadline=None)
@given(offset=offsets, dv=dvs, speed=st.floats(0, 6))
def test_a_blend_starts_at_the_setpoint_joins_the_plan_and_keeps_the_limits(offset, dv, speed):
    tr = _line(speed)
    p0 = tr.position_enu_m[0] + np.array(offset)
    v0 = tr.velocity_enu_mps[0] + np.array(dv)
    b = blend_into(p0, v0, tr, LIM)
    assert np.all(np.diff(b.t_s) > 0)
    assert np.allclose(b.position_enu_m[0], p0) and np.allclose(b.velocity_enu_mps[0], v0)
    late = b.t_s > b.t_s[-1] - 10.0  # its end is the plan itself
    p_plan = np.array([sample(tr, t)[0] for t in b.t_s[late]])
    assert np.allclose(b.position_enu_m[late], p_plan, atol=1e-6)
    # from a velocity within the limits, the whole stays within them (5 % for the finite differences)
    assert limit_ratios(b.t_s, b.position_enu_m[None], LIM).max() <= 1.05


@settings(max_examples=40, deadline=None)
@given(v0=st.tuples(st.floats(-8, 8), st.floats(-8, 8), st.floats(-1.5, 2.7)))
def test_brake_stops_within_the_accelerations(v0):
    b = brake(np.zeros(3), v0, LIM)
    assert np.allclose(b.velocity_enu_mps[-1], 0.0) and np.allclose(b.velocity_enu_mps[0], v0)
    acc = np.diff(b.velocity_enu_mps, axis=0) / np.diff(b.t_s)[:, None]
    assert np.linalg.norm(acc[:, :2], axis=1).max() <= LIM.max_accel_mps2 * 1.001
    assert acc[:, 2].max() <= LIM.max_accel_up_mps2 * 1.001 and -acc[:, 2].min() <= LIM.max_accel_down_mps2 * 1.001


@pytest.fixture(scope="module")
def mid_flight():
    plan = plan_case("case1", (60, 40, 26))
    t = 0.4 * plan.trajectories[0].duration_s
    pv = [sample(tr, t) for tr in plan.trajectories]
    now = FormationNow(plan.grid.enu_to_index(np.array([p for p, _ in pv])), np.array([v for _, v in pv]))
    return plan, now, t


def test_a_replan_starts_where_the_formation_is_and_avoids_a_new_obstacle(mid_flight):
    plan, now, _ = mid_flight
    g = plan.grid
    ahead = plan.leader_route[int(0.6 * len(plan.leader_route))]
    ij = np.indices(g.shape[:2]).transpose(1, 2, 0)
    wall = (np.linalg.norm(ij - ahead[:2], axis=2) <= 3.0)[:, :, None] & np.ones(g.shape, bool)  # a 45 m cylinder
    new = replan_formation(g, now, (60, 40, 26), plan.params, wall)
    here = g.index_to_enu(now.positions_ijk)
    for k, tr in enumerate(new.trajectories):
        assert np.linalg.norm(tr.position_enu_m[0] - here[k]) < g.cell_m / 2  # from where it is, not from the start
        cells = np.clip(g.enu_to_cell(tr.position_enu_m), 0, np.array(g.shape) - 1)
        assert not wall[tuple(cells.T)].any(), f"vehicle {k} crosses the new obstacle"
    old_cells = np.clip(g.enu_to_cell(plan.trajectories[0].position_enu_m), 0, np.array(g.shape) - 1)
    assert wall[tuple(old_cells.T)].any()  # the old plan went through it


def test_a_zone_over_the_goal_is_refused_naming_the_zone_not_the_terrain(mid_flight):
    """bench replan's random zones fell over the goal twice in 65 events, refused as "goal ... is inside terrain"
    (the zone merged into the grid): the refusal now says the goal lies inside the new obstacle."""
    from planner.formation_model import FormationError

    plan, now, _ = mid_flight
    g = plan.grid
    goal = (60, 40, 26)
    ij = np.indices(g.shape[:2]).transpose(1, 2, 0)
    zone = (np.linalg.norm(ij - np.array(goal[:2]), axis=2) <= 3.0)[:, :, None] & np.ones(g.shape, bool)
    with pytest.raises(FormationError, match=r"the goal \(60, 40, 26\) lies inside the new obstacle"):
        replan_formation(g, now, goal, plan.params, zone)


def test_the_first_part_of_a_replan_is_the_whole_ones_beginning(mid_flight):
    plan, now, _ = mid_flight
    whole = replan_formation(plan.grid, now, (58, 30, 28), plan.params)
    first = replan_formation(plan.grid, now, (58, 30, 28), plan.params, first_cycles=5)
    assert len(first.cycles) == 5 < len(whole.cycles) and first.trajectories
    assert np.allclose(first.positions, whole.positions[:5])
    assert np.allclose(first.trajectories[0].velocity_enu_mps[-1], 0.0)  # it ends at rest if nothing follows


@settings(max_examples=40, deadline=None)
@given(offset=offsets, dv=dvs, seconds=st.sampled_from([0.0, 0.1, 0.3, 1.0]))
def test_a_blend_into_a_route_nearly_flown_goes_to_its_end_and_keeps_the_limits(offset, dv, seconds):
    """A replan that comes when the vehicle is past (nearly) all of the new route: one point left, or a
    fraction of a second (seen in flight: a new goal joined late gave a one-sample trajectory)."""
    n = int(round(seconds / 0.1)) + 1
    t = np.arange(n) * 0.1
    tr = Trajectory(t, np.tile([100.0, 20.0, 50.0], (n, 1)), np.zeros((n, 3)))
    p0, v0 = tr.position_enu_m[0] + np.array(offset), np.array(dv)
    b = blend_into(p0, v0, tr, LIM)
    assert np.all(np.diff(b.t_s) > 0) and len(b.t_s) == len(b.position_enu_m) == len(b.velocity_enu_mps)
    assert np.allclose(b.position_enu_m[0], p0) and np.allclose(b.position_enu_m[-1], tr.position_enu_m[-1])
    assert limit_ratios(b.t_s, b.position_enu_m[None], LIM).max() <= 1.05
