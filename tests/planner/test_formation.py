"""Formation planning: shapes, the cycle loop, both engines, safety and bad input."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import PlanningError
from planner.fm2 import FM2Params
from planner.formation import Engine, FormationError, FormationParams, plan_formation
from planner.grid import Grid, grid_from_heightmap
from planner.shapes import block, offsets_m, polygon, swarm, triangle


def test_triangle_is_equation_1_with_b_scaling_the_lateral():
    sh = triangle(4, 8)
    g = sh.partial_goals_xy([50, 40], [1.0, 0.0], [1.0, 1.5])
    assert np.allclose(g, [[42, 48], [42, 40 - 12]])  # P - 2 d1 v +- B d2 u (u = v turned left)
    g = sh.partial_goals_xy([0, 0], [0.0, 1.0], [2.0, 2.0])  # flying north: left is west
    assert np.allclose(g, [[-16, -8], [16, -8]])


def test_polygon_has_leader_on_first_vertex_and_equal_sides():
    sh = polygon(5, 10.0)
    pts = np.vstack([[0, 0], sh.offsets_cells[:, :2]])
    d = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    assert sh.n_followers == 4 and np.allclose(d, d[0])
    assert np.allclose(np.linalg.norm(pts - [-10, 0], axis=1), 10)  # centre r behind the leader
    sw = swarm(6, 5.0)
    assert not sw.has_leader and sw.n_vehicles == 6
    o = offsets_m([[-30, 15, 0], [-30, -15, 3]], 15.0)
    assert np.allclose(o.offsets_cells, [[-2, 1, 0], [-2, -1, 0.2]])


def test_block_rows_are_centred_behind_the_leader():
    sh = block(7, 5.0, columns=3)
    o = sh.offsets_cells
    assert sh.n_followers == 7 and np.all(o[:, 2] == 0)
    assert np.allclose(o[:3], [[-5, 5, 0], [-5, 0, 0], [-5, -5, 0]])
    assert np.allclose(o[6], [-15, 0, 0])  # the last, partial row centred on the leader's track
    assert len(block(32, 5.0).offsets_cells) == 32


@pytest.mark.parametrize("make, why", [
    (lambda: triangle(0, 8), "> 0"), (lambda: triangle(4, -1), "> 0"), (lambda: polygon(2, 5), "3 sides"),
    (lambda: swarm(0, 5), "at least one"), (lambda: offsets_m(np.zeros((0, 3)), 15), "n >= 1"),
    (lambda: block(0, 5), "at least one"), (lambda: block(4, 0), "> 0"),
])
def test_bad_shapes(make, why):
    with pytest.raises(PlanningError, match=why):
        make()


def _valley(nx=60, ny=40, nz=20) -> Grid:
    """A valley running east between two ridges."""
    x, y = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    ground = 2 + 6 * np.exp(-((y - 6) / 4.0) ** 2) + 6 * np.exp(-((y - 34) / 4.0) ** 2) + 0.03 * x
    return grid_from_heightmap(ground * 15.0, 15.0, nz)


@pytest.fixture(scope="module")
def valley_plans():
    g = _valley()
    out = {}
    for eng in Engine:
        out[eng] = plan_formation(g, (6, 20, 10), (54, 20, 10), FormationParams(triangle(2, 4), engine=eng,
                                                                                    cycle_s=3.0))
    return g, out


def test_cycle_loop_reaches_the_goal_safely(valley_plans):
    g, plans = valley_plans
    fp = plans[Engine.FAST]
    assert np.linalg.norm(fp.cycles[-1].positions[0] - [54, 20, 10]) < 1.0
    assert min(c.min_separation_cells for c in fp.cycles) >= 2.0
    assert min(c.height_above_ground_cells.min() for c in fp.cycles) >= 1.0
    assert all(len(t.t_s) > 10 for t in fp.trajectories) and len(fp.trajectories) == 3
    # the advance is bounded by the vehicles' speed (8 m/s for 3 s = 1.6 cells per cycle)
    steps = np.linalg.norm(np.diff(np.concatenate([[fp.initial_positions], fp.positions]), axis=0), axis=2)
    assert steps.max() <= 8.0 * 3.0 / 15.0 + 1e-6
    # without a flight level the followers fly at the leader's height
    z = fp.positions[5:-5, :, 2]
    assert np.abs(z[:, 1:] - z[:, :1]).max() <= 1.5


def test_engines_agree_within_one_cell(valley_plans):
    g, plans = valley_plans
    a, b = plans[Engine.FAST], plans[Engine.FAITHFUL]
    assert len(a.cycles) == len(b.cycles)
    assert np.linalg.norm(a.positions - b.positions, axis=2).max() <= 1.0


def test_b_grows_near_obstacles(valley_plans):
    g, plans = valley_plans
    b = np.array([c.b for c in plans[Engine.FAST].cycles])
    assert b.min() >= 1.0 and b.max() <= 2.0
    assert b.max() > 1.05  # the ridges push the followers out


def test_trajectory_samples_keep_the_limits(valley_plans):
    g, plans = valley_plans
    for tr in plans[Engine.FAST].trajectories:
        speed = np.linalg.norm(tr.velocity_enu_mps[:, :2], axis=1)
        assert speed.max() <= 8.0 * 1.3  # Hermite joins overshoot the cycle average a little
        assert np.all(np.diff(tr.t_s) > 0)


def test_unsafe_plans_fail_with_when_where_who():
    """A shape tighter than the safe distance is refused before any cycle, naming the pair; a block that
    fits but cannot make its way along the valley fails at the cycle, naming the vehicle and where it is."""
    g = _valley()
    with pytest.raises(FormationError, match=r"puts leader and follower 1 only 1.41 cells apart where it starts"):
        plan_formation(g, (6, 20, 10), (54, 20, 10), FormationParams(triangle(0.5, 1.0), safe_distance_cells=3.0))
    with pytest.raises(FormationError, match=r"cycle 4 \(t = \d+ s\): follower \d+ at \(.*\) cannot reach .* "
                                             r"close the way since cycle 1\)"):
        plan_formation(g, (6, 20, 10), (54, 20, 10), FormationParams(block(12, 2.0), safe_distance_cells=2.0))


def test_neighbours_stepping_to_one_spot_step_again_or_hold_and_the_block_flies(monkeypatch):
    """Every vehicle avoids where the others are, not where they go: a leader and 99 followers 3 cells apart
    on the paper's map (its Case 1) had two neighbours end the first cycle 1.62 cells apart; at the flight
    level of Case 2 one was walled in by the others' safe distance at the second. Advanced again against where the others end, or held a cycle,
    they keep the safe distance; with neither the same plan is refused."""
    import planner.formation as formation
    from planner.scenarios import PAPER_GOAL_IJK, PAPER_START_IJK, case_params, paper_scenario

    sc = paper_scenario()
    params = replace(case_params("case1"), shape=block(99, 3.0))
    fp = plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, params, only_cycles=8)
    assert min(c.min_separation_cells for c in fp.cycles) >= 2.0
    assert np.linalg.norm(fp.positions[-1] - fp.positions[0], axis=1).min() > 3.0  # every vehicle is on its way
    monkeypatch.setattr(formation, "APART_ROUNDS", 0)
    monkeypatch.setattr(formation, "HELD_CYCLES", 0)
    with pytest.raises(FormationError, match=r"cycle 1 .* only 1\.\d+ cells apart"):
        plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, params, only_cycles=2)


def test_a_plan_whose_vehicles_keep_apart_by_themselves_is_the_papers_to_the_bit(valley_plans, monkeypatch):
    import planner.formation as formation

    g, plans = valley_plans
    monkeypatch.setattr(formation, "APART_ROUNDS", 0)
    monkeypatch.setattr(formation, "HELD_CYCLES", 0)
    plain = plan_formation(g, (6, 20, 10), (54, 20, 10), FormationParams(triangle(2, 4), cycle_s=3.0))
    assert np.array_equal(plain.positions, plans[Engine.FAST].positions)


@pytest.mark.parametrize("kw, why", [
    (dict(leader_speed_mps=0), "leader speed"), (dict(cycle_s=-1), "cycle time"),
    (dict(fm2=FM2Params(saturation_m=None)), "saturation"),
])
def test_bad_params(kw, why):
    g = _valley()
    with pytest.raises(PlanningError, match=why):
        plan_formation(g, (6, 20, 10), (54, 20, 10), FormationParams(triangle(2, 4), **kw))


def test_formation_wider_than_the_map():
    g = _valley()
    with pytest.raises(FormationError, match="wider than the map"):
        plan_formation(g, (6, 20, 10), (54, 20, 10), FormationParams(polygon(4, 40.0)))


def test_a_block_that_hangs_off_the_map_where_it_starts_is_refused_before_any_cycle():
    """A leader and 99 followers in a block 5 cells apart, starting near the paper map's west edge: its last
    rows fall off the map; moved onto the edge two would share a place (the plan used to fail at cycle 0
    with "only 1.00 cells apart"). Refused at once, naming the place, no cycle planned."""
    from planner.scenarios import paper_scenario

    sc = paper_scenario()
    cycles = []
    with pytest.raises(FormationError, match=r"does not fit where it starts: follower \d+'s place .* is off the map"):
        plan_formation(sc.grid, sc.start_ijk, sc.goal_ijk, FormationParams(block(99, 5.0)),
                       progress=lambda c, f: cycles.append(c))
    assert cycles == []
    with pytest.raises(FormationError, match=r"puts follower \d+ and follower \d+ only 0.50 cells apart where it starts"):
        plan_formation(sc.grid, sc.start_ijk, sc.goal_ijk, FormationParams(block(8, 0.5)))  # its own spacing


def test_a_place_just_off_the_map_that_keeps_its_distance_is_flown():
    """A follower ahead and to the left, whose nominal place at the goal is beyond the map's east end: moved
    onto the edge it is still apart from the others, so the plan goes on (the check refuses only a clash)."""
    g = _valley()
    shape = offsets_m([[30.0, 60.0, 0.0], [-30.0, -60.0, 0.0]], 15.0)
    fp = plan_formation(g, (6, 20, 10), (g.shape[0] - 2, 20, 10), FormationParams(shape))
    assert fp.cycles and fp.cycles[-1].min_separation_cells >= 2.0


def test_swarm_follows_a_virtual_leader():
    g = _valley()
    fp = plan_formation(g, (6, 20, 10), (54, 20, 10), FormationParams(swarm(3, 3.0)))
    assert fp.vehicle_names == ["vehicle 1", "vehicle 2", "vehicle 3"]
    centre = fp.cycles[-1].positions.mean(axis=0)
    assert np.linalg.norm(centre[:2] - [54, 20]) < 2.0


def test_heading_looks_ahead_and_turns_within_the_followers_reach():
    # a valley that bends: east, then north-east; the formation turns no faster than its farthest
    # follower can swing round with the speed it has beyond the leader's
    nx, ny, nz = 70, 60, 20
    x, y = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    centre = np.where(x < 30, 15.0, 15.0 + (x - 30) * 0.9)
    ground = 2 + 8 * (1 - np.exp(-((y - centre) / 9.0) ** 2))
    g = grid_from_heightmap(ground * 15.0, 15.0, nz)
    params = FormationParams(triangle(2, 4), cycle_s=3.0)
    fp = plan_formation(g, (6, 15, 8), (64, 46, 8), params)
    v = np.array([c.heading_xy for c in fp.cycles])
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    turn = np.abs(np.angle(np.exp(1j * np.diff(np.arctan2(v[:, 1], v[:, 0])))))
    reach = np.linalg.norm([4.0, 4.0])
    spare = (params.limits.max_speed_mps - params.leader_speed_mps) * params.cycle_s / 15.0
    assert turn.max() <= spare / reach + 1e-9
    assert np.degrees(np.arctan2(v[-1, 1], v[-1, 0])) > 20  # it did turn towards the north-east
    assert abs(v[0, 1]) < 0.3  # and it started facing down the valley, east


def test_a_block_of_many_followers_stays_apart():
    g = _valley(nx=70, ny=40, nz=20)
    fp = plan_formation(g, (16, 20, 10), (60, 20, 10), FormationParams(block(9, 4.0), cycle_s=3.0))
    assert len(fp.vehicle_names) == 10
    assert min(c.min_separation_cells for c in fp.cycles) >= 2.0
    assert min(c.height_above_ground_cells.min() for c in fp.cycles) >= 1.0


def test_goals_stay_at_the_flight_level_where_it_fits_under_the_top():
    # ridges so high that their flight level would be above the map: partial goals that B pushes
    # onto them move to the nearest column where the level fits, still at the level
    from planner.fm2 import FlightLevel

    g = _valley(nz=12)
    level = 4
    fits = g.surface + level <= g.shape[2] - 1
    assert (~fits).sum() > 100
    fp = plan_formation(g, (6, 20, 7), (54, 20, 7), FormationParams(triangle(2, 9), cycle_s=3.0,
                                                                    fm2=FM2Params(flight_level=FlightLevel(level))))
    goals = np.array([c.partial_goals for c in fp.cycles])[:, 1:]
    cells = np.rint(goals).astype(int)
    assert np.all(fits[cells[..., 0], cells[..., 1]])
    assert np.all(goals[..., 2] - g.surface[cells[..., 0], cells[..., 1]] == level)
    assert max(c.b.max() for c in fp.cycles) > 1.3  # B did push them out towards the ridges


def test_only_the_leaders_w_has_the_flight_level():
    from planner.fm2 import FlightLevel, velocity_map
    from planner.formation import vehicle_speed_map
    from planner.partial_paths import clearance_grid

    g = _valley()
    fm2 = FM2Params(flight_level=FlightLevel(4))
    fp = plan_formation(g, (6, 20, 7), (54, 20, 7), FormationParams(triangle(2, 4), cycle_s=3.0, fm2=fm2),
                        only_cycles=2)
    w_leader, w_follower = vehicle_speed_map(fp, 1, 0), vehicle_speed_map(fp, 1, 1)
    cg = clearance_grid(g, 1.0)
    others = np.zeros(g.shape, bool)
    for p in np.rint(fp.cycles[0].positions[1:]).astype(int):
        others[tuple(p)] = True
    assert np.allclose(w_leader, velocity_map(cg.with_obstacles(others), fm2))
    band_free = FM2Params(flight_level=None)
    others = np.zeros(g.shape, bool)
    for k in (0, 2):
        others[tuple(np.rint(fp.cycles[0].positions[k]).astype(int))] = True
    assert np.allclose(w_follower, velocity_map(cg.with_obstacles(others), band_free))


def test_steep_ridges_under_a_flight_level_do_not_trap_the_followers():
    # ridges 15 cells high in a 20-cell map, slopes steeper than the level band is thick: with the
    # band in the followers' W they turned back and forth under the map's top and never arrived
    from planner.fm2 import FlightLevel

    x, y = np.meshgrid(np.arange(60), np.arange(40), indexing="ij")
    ground = 2 + 15 * np.exp(-((y - 8) / 4.0) ** 2) + 15 * np.exp(-((y - 32) / 4.0) ** 2)
    g = grid_from_heightmap(ground * 15.0, 15.0, 20)
    fp = plan_formation(g, (6, 20, 8), (54, 20, 8), FormationParams(
        triangle(2, 6), cycle_s=3.0, fm2=FM2Params(flight_level=FlightLevel(5)), max_cycles=150))
    assert len(fp.cycles) < 100
    assert np.linalg.norm(fp.cycles[-1].positions[0] - [54, 20, 8]) < 1.0


def test_a_formation_that_cannot_settle_at_the_goal_fails_saying_who(monkeypatch):
    import planner.formation as formation

    monkeypatch.setattr(formation, "SETTLE_CYCLES", 0)  # no time at all to settle after the route's end
    with pytest.raises(FormationError, match=r"cycle \d+ \(t = \d+ s\): the leader's route ended 0 cycles ago "
                                             r"but .+ at \(.+\) is still [\d.]+ cells from its place"):
        plan_formation(_valley(), (6, 20, 10), (54, 20, 10), FormationParams(triangle(2, 4), cycle_s=3.0))


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 100), st.integers(0, 10_000), st.integers(0, 119), st.integers(0, 89), st.integers(8, 38))
def test_only_the_vehicles_within_the_saturation_distance_of_a_window_change_its_w(n, seed, i, j, k):
    """Up to 100 vehicles anywhere over the paper's terrain, a fast engine's window anywhere: ``W_i`` and the
    keep-out in the window from the vehicles within reach (saturation distance plus a cell) are those
    from every vehicle, to the last bit; the plan is the same as with all of them in ``W_i``."""
    from planner.partial_paths import _keep_out, _nearest_other_sq, _window, others_within_reach, reach_cells
    from planner.scenarios import paper_scenario

    grid = paper_scenario().grid
    params = FormationParams(block(3, 5.0))
    maps = _cycle_maps(grid, params)
    rng = np.random.default_rng(seed)
    others = rng.integers(0, grid.shape, size=(n, 3))
    start = np.array([i, j, k], float)
    win = _window(np.vstack([start, start + rng.integers(-3, 4, size=3)]), params.window_margin_cells, maps.shape)
    near = others_within_reach(maps, win, others, params.safe_distance_cells + 1.0)
    assert len(near) <= len(others)
    terrain_d = maps.terrain_d_m[win]
    radius = params.safe_distance_cells + 1.0
    # every vehicle, exact; those within reach, exact; those within reach, each only within its reach (the plan's)
    near_sq = [_nearest_other_sq(maps, win, others), _nearest_other_sq(maps, win, near),
               _nearest_other_sq(maps, win, near, reach_cells(maps, radius))]
    w_all, w_near, w_boxed = (maps.speed(np.minimum(terrain_d, np.sqrt(sq) * grid.cell_m), grid.occupied[win], win,
                                         leader=False) for sq in near_sq)
    assert np.array_equal(w_all, w_near) and np.array_equal(w_all, w_boxed)
    keep_all, keep_near, keep_boxed = (_keep_out(maps, win, sq, start, radius) for sq in near_sq)
    assert np.array_equal(keep_all, keep_near) and np.array_equal(keep_all, keep_boxed)


_MAPS: dict = {}


def _cycle_maps(grid, params):
    """One CycleMaps of the paper grid for every example (its terrain distance map takes a second)."""
    from planner.partial_paths import CycleMaps

    if "paper" not in _MAPS:
        _MAPS["paper"] = CycleMaps(grid, params, grid)
    return _MAPS["paper"]


@pytest.mark.parametrize("rounds, held, refused", [(0, 3, r"cycle 7 .* only 1\.\d+ cells apart"),
                                                   (4, 0, r"cycle 1 .* cannot reach its partial goal"),
                                                   (4, 3, None)])
def test_a_tight_block_in_the_valley_flies_only_with_both_steps_again_and_holds(monkeypatch, rounds, held, refused):
    """Eight followers at the safe distance up a valley: a follower walled in at the first cycle must hold, and
    two neighbours that step to one spot at the seventh must step again; with both the block flies apart."""
    import planner.formation as formation

    monkeypatch.setattr(formation, "APART_ROUNDS", rounds)
    monkeypatch.setattr(formation, "HELD_CYCLES", held)
    params = FormationParams(block(8, 2.0), safe_distance_cells=2.0)
    if refused:
        with pytest.raises(FormationError, match=refused):
            plan_formation(_valley(), (6, 20, 10), (54, 20, 10), params)
    else:
        fp = plan_formation(_valley(), (6, 20, 10), (54, 20, 10), params)
        assert min(c.min_separation_cells for c in fp.cycles) >= 2.0
        assert np.linalg.norm(fp.positions[-1, 0] - np.array([54, 20, 10])) < 1.5
