"""Spread transfers: vehicles standing close together never come closer than the safe distance once
two of them are above the take-off zone, whatever their homes and starts."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.flight.spread import NEAR_GROUND_M, leg_states, least_separation_above_ground, plan_spread, spread_trajectories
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


def _low_distances_kept(trajs, ups, dt_s: float = 0.1) -> float:
    """The worst shortfall (m, <= 0 when kept) of the low distance between two vehicles either of which is
    at or below its hover height (+ 0.5 m), at every ``dt_s``."""
    from gcs.flight.spread_timed import low_need_m

    end = trajs[0].t_s[-1]
    t = np.arange(0.0, end, dt_s)
    p = np.stack([np.column_stack([np.interp(t, tr.t_s, tr.position_enu_m[:, i]) for i in range(3)]) for tr in trajs], axis=1)
    high = p[..., 2] > ups[None, :, 2] + 0.5
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=3)
    need = low_need_m(ups)[None]
    either_low = ~(high[:, :, None] & high[:, None, :])
    short = np.where(either_low, need - d, -np.inf)
    n = len(trajs)
    short[:, np.arange(n), np.arange(n)] = -np.inf
    return float(short.max())


def test_vehicles_at_one_spot_fan_out_low_and_climb_at_once():
    """Ten vehicles at one spot to a block formation at 60 m over flat ground (PX4 SITL's): each crosses
    at its hover height to under its start and climbs there, all at once (the columns are the starts'
    distance apart): the spread-out takes the slowest vehicle's own transfer; from one column it took 3.8x."""
    from gcs.cli.bench_transfer import formation_starts_enu
    from gcs.flight.spread import alone_transfer_s, highest_z_m, plan_spread_out

    starts = formation_starts_enu(10)
    ups = np.array([[0.0, 0.0, 10.0]] * 10)
    floors = np.maximum(starts[:, 2], 30.0)
    legs = plan_spread_out(ups, starts, floors, SAFE_M + 4.0, low_allowed=np.ones(10, bool))
    trajs = spread_trajectories(legs)
    alone = max(alone_transfer_s(f, u, s) for f, u, s in zip(floors, ups, starts))
    assert trajs[0].t_s[-1] <= 1.3 * alone
    assert all(l[0].low and l[0].t0_s == 0.0 for l in legs)  # all leave at once, low
    assert max(highest_z_m(l) for l in legs) == 60.0
    assert least_separation_above_ground(trajs, ups[:, 2] + 0.5 - NEAR_GROUND_M) >= SAFE_M + 4.0
    without = spread_trajectories(plan_spread_out(ups, starts, floors, SAFE_M + 4.0))  # low ways not allowed
    assert without[0].t_s[-1] > 2.0 * trajs[0].t_s[-1]


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 6), st.sampled_from([0.0, 3.0, 5.0, 8.0, 20.0]), st.data())
def test_low_ways_keep_the_vehicles_apart_at_every_tenth_of_a_second(n, spacing_m, data):
    """Homes in a line (or at one spot), starts anywhere around, low ways allowed: above their hover
    heights no two come within the safe distance; while either is low, they keep LOW_SEPARATION_M (or
    their homes' distance, closer) at every 0.1 s; everyone at its start at the end."""
    from gcs.flight.spread import plan_spread_out

    homes = np.column_stack([np.arange(n) * spacing_m, np.zeros(n)])
    xy = data.draw(st.lists(st.tuples(st.floats(-5, 5), st.floats(-150, 150)), min_size=n, max_size=n))
    zs = data.draw(st.lists(st.floats(30.0, 90.0), min_size=n, max_size=n))
    x0 = data.draw(st.floats(-150, 100))
    starts = np.array([[x0 + 45.0 * k + x, y, z] for k, ((x, y), z) in enumerate(zip(xy, zs))])  # 35 m apart at least
    starts = starts[data.draw(st.permutations(range(n)))]  # their low ways cross
    ups = np.column_stack([homes, np.full(n, 10.0)])
    legs = plan_spread_out(ups, starts, np.maximum(starts[:, 2], 30.0), SAFE_M + 2.0, low_allowed=np.ones(n, bool))
    trajs = spread_trajectories(legs)
    assert least_separation_above_ground(trajs, np.full(n, 10.5 - NEAR_GROUND_M)) >= SAFE_M
    assert _low_distances_kept(trajs, ups) <= 0.3  # straight between the search's 0.5 s samples, nearly
    for tr, s in zip(trajs, starts):
        assert np.allclose(tr.position_enu_m[-1], s, atol=1e-6)


def test_two_low_ways_that_cross_are_flown_one_after_the_other():
    """Homes 20 m apart, starts across each other's way, ways of one length: crossing low together they
    would meet where the ways cross; one waits or climbs first, and they keep LOW_SEPARATION_M there,
    in no more than the slower one's own transfer."""
    from gcs.flight.spread import alone_transfer_s, plan_spread_out

    ups = np.array([[0.0, 0.0, 10.0], [20.0, 0.0, 10.0]])
    starts = np.array([[100.0, 80.0, 60.0], [-80.0, 80.0, 60.0]])
    legs = plan_spread_out(ups, starts, np.full(2, 60.0), SAFE_M + 4.0, low_allowed=np.ones(2, bool))
    assert not (all(l[0].low for l in legs) and all(l[0].t0_s == 0 for l in legs))
    trajs = spread_trajectories(legs)
    assert _low_distances_kept(trajs, ups) <= 0.3
    assert trajs[0].t_s[-1] <= max(alone_transfer_s(60.0, u, s) for u, s in zip(ups, starts)) + 1e-6


def test_a_low_way_only_over_ground_no_higher_than_the_home():
    """A hill between a home and its start, or beside the way within a sidestep: that vehicle climbs first;
    over flat ground the other goes low."""
    from gcs.flight.spread import low_ways_allowed
    from planner.grid import grid_from_heightmap

    ground_m = np.full((40, 40), 5.0)
    ground_m[:20, 10:14] = 25.0  # a ridge across the western half, 100-140 m north
    g = grid_from_heightmap(ground_m, cell_m=10.0, nz=12)
    ground = float(g.ground_top_m(np.array([[0, 0, 0]]))[0])
    ups = np.array([[55.0, 5.0, ground + 10.0], [255.0, 5.0, ground + 10.0]])
    starts = np.array([[55.0, 300.0, 60.0], [255.0, 300.0, 60.0]])
    assert low_ways_allowed(g, ups, starts).tolist() == [False, True]
    assert low_ways_allowed(g, ups, np.array([[55.0, 500.0, 60.0], [255.0, 300.0, 60.0]])).tolist() == [False, True]
    beside = np.full((40, 40), 5.0)
    beside[6, :] = 25.0  # a wall 60-70 m east, 5 m beside the first way: within its sidestep
    assert low_ways_allowed(grid_from_heightmap(beside, cell_m=10.0, nz=12), ups, starts).tolist() == [False, True]
    beside[6, :], beside[7, :] = 5.0, 25.0  # 70-80 m east: out of its reach
    assert low_ways_allowed(grid_from_heightmap(beside, cell_m=10.0, nz=12), ups, starts).tolist() == [True, True]


def test_a_line_of_homes_5_m_apart_steps_aside_where_low_ways_would_pass_the_neighbours():
    """Ten and thirty vehicles in a line 5 m apart to a block formation: neighbours' straight low ways run
    along the line and pass each other's homes (so one of each pair had to climb and cross above: 1.56x
    the slowest alone for ten); stepping SIDESTEP_M aside first, they pass at more than LOW_SEPARATION_M
    and leave together: at most 1.3x, apart above 12 m and low."""
    from gcs.cli.bench_transfer import formation_starts_enu
    from gcs.flight.spread import alone_transfer_s, highest_z_m, plan_spread_out
    from gcs.flight.spread_timed import SIDESTEP_M

    for n in (10, 30):
        starts = formation_starts_enu(n)
        ups = np.column_stack([np.arange(n) * 5.0, np.zeros(n), np.full(n, 10.0)])
        under = np.full(n, 15.0)
        floors = np.maximum(starts[:, 2], under)
        alone = max(alone_transfer_s(f, u, s) for f, u, s in zip(floors, ups, starts))
        legs = plan_spread_out(ups, starts, floors, SAFE_M + 4.0, low_allowed=np.ones(n, bool), under_floors_z_m=under)
        trajs = spread_trajectories(legs)
        assert trajs[0].t_s[-1] <= 1.3 * alone, (n, trajs[0].t_s[-1] / alone)
        stepped = [l for l in legs if len(l) == 3 and l[0].low and l[1].low]
        assert stepped and all(abs(np.linalg.norm(l[0].b - l[0].a) - SIDESTEP_M) < 1e-9 for l in stepped)
        assert max(highest_z_m(l) for l in legs) == 60.0
        assert least_separation_above_ground(trajs, ups[:, 2] + 0.5 - NEAR_GROUND_M) >= SAFE_M + 4.0
        assert _low_distances_kept(trajs, ups) <= 0.3


def _field_spread_out(n: int):
    """``n`` homes in rows of ten, 5 m apart (`sim --per-row 10`), hovering at 10 m, to a block formation at
    60 m, low ways allowed: (hover points, starts, crossing floors, the offboard spread-out's legs)."""
    from gcs.cli.bench_transfer import formation_starts_enu
    from gcs.flight.spread import plan_spread_out

    starts = formation_starts_enu(n)
    k = np.arange(n)
    ups = np.column_stack([(k % 10) * 5.0, -(k // 10) * 5.0, np.full(n, 10.0)])
    floors = np.maximum(starts[:, 2], 15.0)
    legs = plan_spread_out(ups, starts, floors, SAFE_M + 4.0, low_allowed=np.ones(n, bool),
                           under_floors_z_m=np.full(n, 15.0))
    return ups, starts, floors, legs


def test_fifty_vehicles_in_a_field_spread_out_on_one_clock_not_in_a_stack():
    """Fifty homes in rows of ten, 5 m apart (`sim --per-row 10`), to a block formation at 60 m: the timed
    search (up to MAX_VEHICLES) keeps everyone at the formation's height, apart above 12 m and low,
    within 1.6x the slowest alone; stacked, the highest would cross a kilometre and a half up."""
    from gcs.flight.spread import alone_transfer_s, highest_z_m

    ups, starts, floors, legs = _field_spread_out(50)
    trajs = spread_trajectories(legs)
    assert max(highest_z_m(l) for l in legs) == 60.0
    assert trajs[0].t_s[-1] <= 1.6 * max(alone_transfer_s(f, u, s) for f, u, s in zip(floors, ups, starts))
    assert least_separation_above_ground(trajs, ups[:, 2] + 0.5 - NEAR_GROUND_M) >= SAFE_M + 4.0
    assert _low_distances_kept(trajs, ups) <= 0.3


def test_sixty_vehicles_in_a_field_leave_in_two_waves_at_the_formations_height_not_in_a_stack():
    """Above MAX_VEHICLES the timed search would take minutes (100 took ten): sixty homes in rows of ten leave in
    two waves of thirty, the one whose starts lie farther first; the second leaves before the first is at rest
    (as early as it keeps clear of it), every vehicle at the formation's 60 m (stacked, the highest would cross
    two kilometres up), all apart above 12 m and low."""
    from gcs.flight.spread import highest_z_m
    from gcs.flight.spread_timed import MAX_VEHICLES

    assert 60 > MAX_VEHICLES
    ups, starts, _, legs = _field_spread_out(60)
    far = np.linalg.norm(starts[:, :2] - ups[:, :2].mean(axis=0), axis=1)
    first = far >= np.sort(far)[30]
    assert first.sum() == 30
    begins, ends = np.array([l[0].t0_s for l in legs]), np.array([l[-1].end_s for l in legs])
    assert begins[first].min() == 0.0 and 0.0 < begins[~first].min() < ends[first].max()
    assert max(highest_z_m(l) for l in legs) == 60.0
    trajs = spread_trajectories(legs)
    assert least_separation_above_ground(trajs, ups[:, 2] + 0.5 - NEAR_GROUND_M) >= SAFE_M + 4.0
    assert _low_distances_kept(trajs, ups) <= 0.3


def test_where_no_low_way_is_allowed_some_cross_under_the_formations_starts():
    """The same line of ten with low ways not allowed (ground rising along them): climbing to the plan's
    clearance (15 m) and crossing there, under the others' starts, then up, is shorter than crossing over
    the starts (2.19x the slowest alone against 2.66x), still apart above 12 m."""
    from gcs.cli.bench_transfer import formation_starts_enu
    from gcs.flight.spread import plan_spread_out

    starts = formation_starts_enu(10)
    ups = np.column_stack([np.arange(10) * 5.0, np.zeros(10), np.full(10, 10.0)])
    under = np.full(10, 15.0)
    floors = np.maximum(starts[:, 2], under)
    over = spread_trajectories(plan_spread_out(ups, starts, floors, SAFE_M + 4.0))
    legs = plan_spread_out(ups, starts, floors, SAFE_M + 4.0, under_floors_z_m=under)
    trajs = spread_trajectories(legs)
    assert trajs[0].t_s[-1] < 0.9 * over[0].t_s[-1]
    assert any(l[1].a[2] == 15.0 and l[1].b[2] == 15.0 and not l[1].low for l in legs)
    assert least_separation_above_ground(trajs, ups[:, 2] + 0.5 - NEAR_GROUND_M) >= SAFE_M + 4.0


def test_the_preflights_spread_out_is_flown_from_where_the_vehicles_hover_after_a_settle():
    """The preflight plans the spread-out from each home 10 m up; the vehicles hover a little off it (one still
    1.5 m short of its take-off height): each settles straight to its planned point, then the planned legs
    follow as planned, later by the longest settle, so the separation the preflight checked holds; while
    settling no two come closer than their planned points less both gaps. A vehicle farther off than
    SETTLE_WITHIN_M: no legs (the spread-out is searched again from where they are)."""
    from gcs.flight.spread import SETTLE_WITHIN_M, PlannedSpread, settled_legs
    from gcs.flight.transfer import TransferLimits

    ups, _, _, legs = _field_spread_out(10)
    spread = PlannedSpread(ups, legs, TransferLimits())
    rng = np.random.default_rng(7)
    off = rng.normal(size=(10, 3))
    off *= rng.uniform(0.2, 1.0, size=(10, 1)) * SETTLE_WITHIN_M / np.linalg.norm(off, axis=1, keepdims=True)
    off[3] = [0.0, 0.0, -1.5]
    hovers = ups + off
    settled = settled_legs(spread, hovers)
    planned, flown = spread_trajectories(legs), spread_trajectories(settled)
    later = max(l[0].end_s for l in settled)
    assert 0.0 < later <= spread.duration_s - max(l[-1].end_s for l in legs) + 1e-9
    t = planned[0].t_s
    for k, (p, f, h) in enumerate(zip(planned, flown, hovers)):
        assert np.allclose(f.position_enu_m[0], h) and np.allclose(f.position_enu_m[-1], p.position_enu_m[-1])
        # after the settle: the planned trajectory, later by the settle
        assert np.allclose(np.hstack(leg_states(settled[k], t + later)), np.hstack(leg_states(legs[k], t)), atol=1e-9)
    assert least_separation_above_ground(flown, ups[:, 2] + 0.5 - NEAR_GROUND_M) >= SAFE_M + 4.0
    during = flown[0].t_s <= later
    p = np.stack([tr.position_enu_m[during] for tr in flown], axis=1)  # (T, n, 3)
    d = np.linalg.norm(p[:, :, None] - p[:, None], axis=3)
    bound = np.linalg.norm(ups[:, None] - ups[None], axis=2) - 2 * SETTLE_WITHIN_M
    assert np.all(d.min(axis=0) >= bound - 1e-9)
    farther = hovers.copy()
    farther[5, 0] += 2.5
    assert settled_legs(spread, farther) is None
