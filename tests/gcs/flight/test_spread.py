"""Spread transfers: vehicles standing close together never come closer than the safe distance once
two of them are above the take-off zone, whatever their homes and starts."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.flight.spread import NEAR_GROUND_M, least_separation_above_ground, plan_spread, spread_trajectories
from gcs.flight.transfer import TRANSFER_ACROSS, TRANSFER_DOWN, TRANSFER_UP

SAFE_M = 30.0


def _fly(homes_xy, starts):
    ups = np.column_stack([homes_xy, np.full(len(homes_xy), 10.0)])  # hovering at take-off height
    floors = np.maximum(starts[:, 2], 40.0)
    legs = plan_spread(ups, starts, floors, SAFE_M + 2.0)
    return legs, spread_trajectories(legs)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 5), st.floats(1.0, 10.0), st.data())
def test_no_two_vehicles_above_the_take_off_zone_come_closer_than_safe(n, spacing_m, data):
    homes = np.column_stack([np.arange(n) * spacing_m, np.zeros(n)])  # a line on a field, a few metres apart
    # starts of a formation: rows 80 m apart (so at least the safe distance), each anywhere 150 m either side
    angles = data.draw(st.lists(st.floats(0, 2 * np.pi), min_size=n, max_size=n))
    starts = np.array([[200 + 150 * np.cos(a), 100 + 80 * k, 80.0 + 5 * k] for k, a in enumerate(angles)])
    legs, trajs = _fly(homes, starts)
    assert least_separation_above_ground(trajs, np.zeros(n)) >= SAFE_M
    end = trajs[0].t_s[-1]
    for tr, s in zip(trajs, starts):
        assert np.isclose(tr.t_s[-1], end) and np.allclose(tr.position_enu_m[-1], s, atol=1e-6)
        v = np.linalg.norm(tr.velocity_enu_mps[:, :2], axis=1)
        assert v.max() <= TRANSFER_ACROSS[0] + 1e-6
        assert tr.velocity_enu_mps[:, 2].max() <= TRANSFER_UP[0] + 1e-6
        assert -tr.velocity_enu_mps[:, 2].min() <= TRANSFER_DOWN[0] + 1e-6


def test_vehicles_far_apart_climb_together_and_close_ones_one_after_another():
    starts = np.array([[0.0, 400.0, 60.0], [300.0, 400.0, 60.0]])
    far, _ = _fly(np.array([[0.0, 0.0], [300.0, 0.0]]), starts)
    assert [l[0].t0_s for l in far] == [0.0, 0.0]  # their ways never come close: together
    near, trajs = _fly(np.array([[0.0, 0.0], [5.0, 0.0]]), starts[::-1])  # their ways cross
    assert near[1][0].t0_s > 0 and near[0][0].b[2] - near[1][0].b[2] >= SAFE_M
    # the second climbs only once the first is NEAR_GROUND_M + safe higher
    first = trajs[0].position_enu_m[:, 2]
    k = int(np.searchsorted(trajs[0].t_s, near[1][0].t0_s))
    assert first[k] - 10.0 >= NEAR_GROUND_M + SAFE_M


def test_the_vehicles_own_limits_slow_the_transfer_and_the_stagger_keeps_them_apart():
    from dataclasses import replace

    from gcs.flight.transfer import TransferLimits
    from planner.formation_model import VehicleLimits

    slow = TransferLimits.within(replace(VehicleLimits(), max_climb_mps=0.9, max_speed_mps=2.0, max_accel_up_mps2=0.3))
    assert slow.up == (0.9, 0.3) and slow.across == (2.0, TRANSFER_ACROSS[1]) and slow.down == TRANSFER_DOWN
    homes = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    starts = np.array([[300.0, 100.0, 80.0], [150.0, 180.0, 85.0], [0.0, 260.0, 90.0]])
    ups = np.column_stack([homes, np.full(3, 10.0)])
    fast = spread_trajectories(plan_spread(ups, starts, np.full(3, 90.0), SAFE_M + 2.0))
    legs = plan_spread(ups, starts, np.full(3, 90.0), SAFE_M + 2.0, slow)
    trajs = spread_trajectories(legs)
    assert trajs[0].t_s[-1] > 1.5 * fast[0].t_s[-1]
    for tr in trajs:
        assert tr.velocity_enu_mps[:, 2].max() <= 0.9 + 1e-6
        assert np.linalg.norm(tr.velocity_enu_mps[:, :2], axis=1).max() <= 2.0 + 1e-6
    assert least_separation_above_ground(trajs, np.zeros(3)) >= SAFE_M


def test_a_spread_out_takes_at_most_1_3x_the_slowest_vehicle_alone_at_the_usual_layouts():
    """The README's line (the paper's Case 2 to the short goal) from three homes under the leader's start,
    5 m and 20 m apart and all at one spot: the climbs overlap, each vehicle crosses near its own start's
    height (the old stagger stacked everyone above the highest: 371 s for this at 5 m), and no two come
    within the safe distance above the take-off zone."""
    from gcs.flight.spread import SAFE_MARGIN_M, alone_transfer_s, crossing_floors_z, plan_transfers
    from gcs.flight.transfer import TransferLimits
    from gcs.jobs.flights import plan_case

    plan = plan_case("case2", (48, 40, 26))
    g = plan.grid
    starts = np.array([tr.position_enu_m[0] for tr in plan.trajectories])
    ground = float(g.ground_top_m(np.clip(g.enu_to_cell(starts[:1]), 0, np.array(g.shape) - 1))[0])
    limits = TransferLimits.within(plan.params.limits)
    safe_m = plan.params.safe_distance_cells * g.cell_m
    for spacing_m in (5.0, 20.0, 0.0):
        ups = np.array([[starts[0][0] + spacing_m * k, starts[0][1], ground + 10.0] for k in range(3)])
        legs = plan_transfers(plan, ups)
        assert any(l[0].t0_s > 0 for l in legs)  # their ways cross: staggered
        floors = crossing_floors_z(g, ups, starts, plan.params.min_clearance_cells * g.cell_m)
        alone = max(alone_transfer_s(f, u, s, limits) for f, u, s in zip(floors, ups, starts))
        trajs = spread_trajectories(legs)
        assert trajs[0].t_s[-1] <= 1.3 * alone, (spacing_m, trajs[0].t_s[-1], alone)
        assert least_separation_above_ground(trajs, ups[:, 2] - 10.0) >= safe_m + SAFE_MARGIN_M


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 5), st.floats(0.0, 10.0), st.data())
def test_starts_at_any_heights_keep_the_stagger_apart(n, spacing_m, data):
    """Starts anywhere between 20 m and 400 m up, in any order of heights: the vehicle that must cross
    highest climbs first, the others stop at their own heights or a safe distance below the one before."""
    homes = np.column_stack([np.arange(n) * spacing_m, np.zeros(n)])
    zs = data.draw(st.lists(st.floats(20.0, 400.0), min_size=n, max_size=n))
    starts = np.array([[150.0 * np.cos(2 * np.pi * k / n), 150.0 * np.sin(2 * np.pi * k / n), z]
                       for k, z in enumerate(zs)])
    legs, trajs = _fly(homes, starts)
    assert least_separation_above_ground(trajs, np.zeros(n)) >= SAFE_M
    tops = np.array([l[0].b[2] for l in legs])
    firsts = np.argsort([l[0].t0_s for l in legs], kind="stable")
    assert np.all(np.diff(tops[firsts]) <= -SAFE_M + 1e-6)  # each climbs a safe distance below the one before
    for tr, s in zip(trajs, starts):
        assert np.allclose(tr.position_enu_m[-1], s, atol=1e-6)


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 5), st.floats(0.0, 25.0), st.data())
def test_a_timed_spread_out_keeps_them_apart_at_every_tenth_of_a_second(n, spacing_m, data):
    """The offboard spread-out (apart in time as well as height) from a line of homes, or one spot, to
    starts anywhere around at any heights: never two within the safe distance once both have left their
    hover height; everyone at its start at the end, at the transfer's speeds."""
    from gcs.flight.spread import plan_spread_out

    homes = np.column_stack([np.arange(n) * spacing_m, np.zeros(n)])
    xy = data.draw(st.lists(st.tuples(st.floats(-5, 5), st.floats(20, 250)), min_size=n, max_size=n))
    zs = data.draw(st.lists(st.floats(30.0, 150.0), min_size=n, max_size=n))
    x0 = data.draw(st.floats(-200, 100))
    starts = np.array([[x0 + 45.0 * k + x, y, z] for k, ((x, y), z) in enumerate(zip(xy, zs))])  # 35 m apart at least
    ups = np.column_stack([homes, np.full(n, 10.0)])
    legs = plan_spread_out(ups, starts, np.maximum(starts[:, 2], 40.0), SAFE_M + 2.0)
    trajs = spread_trajectories(legs)
    assert least_separation_above_ground(trajs, np.full(n, 10.5 - NEAR_GROUND_M)) >= SAFE_M
    for tr, s in zip(trajs, starts):
        assert np.allclose(tr.position_enu_m[-1], s, atol=1e-6)
        assert np.linalg.norm(tr.velocity_enu_mps[:, :2], axis=1).max() <= TRANSFER_ACROSS[0] + 1e-6


def test_a_timed_spread_out_from_one_spot_flies_level_and_beats_the_stack():
    """Three vehicles at one spot to a level formation at 60 m (PX4 SITL's flat ground): the stacked plan
    climbs the first to 128 m and brings it down again; the timed one keeps everyone at 60 m and ends sooner."""
    from gcs.cli.bench_transfer import formation_starts_enu
    from gcs.flight.spread import plan_spread, plan_spread_out

    starts = formation_starts_enu(3)
    ups = np.array([[0.0, 0.0, 10.0]] * 3)
    floors = np.maximum(starts[:, 2], 30.0)
    timed = plan_spread_out(ups, starts, floors, SAFE_M + 4.0)
    stacked = plan_spread(ups, starts, floors, SAFE_M + 4.0)
    assert max(l[0].b[2] for l in timed) == 60.0 and max(l[0].b[2] for l in stacked) > 120.0
    assert spread_trajectories(timed)[0].t_s[-1] < 0.6 * spread_trajectories(stacked)[0].t_s[-1]
    assert sorted(l[0].t0_s for l in timed)[1] > 0  # not two climbing at once from one spot
