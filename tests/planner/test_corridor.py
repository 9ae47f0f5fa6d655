"""The corridor plan against the whole-map plan: the same path (within a cell) on the paper's grid with
and without the flight level and with other exponents, a corridor much smaller than the map, and the
whole map when the corridor cannot reach (which then says why)."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from planner.corridor import corridor_mask, corridor_time
from planner.errors import PlanningError
from planner.fm2 import FlightLevel, FM2Params, plan, velocity_map
from planner.grid import Grid, grid_from_heightmap
from planner.scenarios import paper_scenario


def _gap(a, b) -> float:
    return float(max(cKDTree(a).query(b)[0].max(), cKDTree(b).query(a)[0].max()))


@pytest.fixture(scope="module")
def paper():
    return paper_scenario()


@pytest.mark.parametrize("params", [FM2Params(), FM2Params(flight_level=FlightLevel(7)), FM2Params(alpha=2.0),
                                    FM2Params(saturation_m=None), FM2Params(order=1)],
                         ids=["default", "level7", "alpha2", "unsaturated", "order1"])
def test_the_corridor_gives_the_whole_maps_path(paper, params):
    from dataclasses import replace

    fast = plan(paper.grid, paper.start_ijk, paper.goal_ijk, params)
    whole = plan(paper.grid, paper.start_ijk, paper.goal_ijk, replace(params, corridor=False))
    assert whole.corridor_share == 1.0 and fast.corridor_share < 0.6
    assert _gap(fast.path.points_ijk, whole.path.points_ijk) <= 1.0
    assert not np.isfinite(fast.t).all()  # the march stopped at the corridor's walls


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
@example(408)
@example(3830)
@example(1483)  # the corridor held a way 3 % slower, 26 cells from the best: now not vouched for, widened
@example(619)   # the largest time gap of seeds 0 to 3099 (7.2e-4), under the grid's ceiling
def test_random_endpoints_on_random_hills_give_the_same_path(seed):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(48), np.arange(40), indexing="ij")
    h = np.full((48, 40), 2.0)
    for _ in range(6):
        cx, cy, r, a = rng.uniform(0, 48), rng.uniform(0, 40), rng.uniform(3, 10), rng.uniform(2, 12)
        h += a * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * r * r))
    grid = grid_from_heightmap(np.minimum(h, 16.0) * 10.0, 10.0, 20)
    s = (int(rng.integers(1, 10)), int(rng.integers(1, 39)), 17)
    g = (int(rng.integers(38, 47)), int(rng.integers(1, 39)), 18)
    fast = plan(grid, s, g)
    whole = plan(grid, s, g, FM2Params(corridor=False))
    # The corridor's arrival times are the whole map's where its path runs (the corridor's job), to the
    # second-order march's own differences at the corridor's walls: seeds 0 to 3099 (2026-12-21) differ by at
    # most 7.2e-4 of the time (seed 619), 13 of them by more than 1e-4, all within a cell of the same path ...
    cells = tuple(np.rint(fast.path.points_ijk).astype(int).T)
    assert np.allclose(fast.t[cells], whole.t[cells], rtol=1e-3, atol=0.0)
    # ... and its path the whole map's within two cells: where two ways tie under the grid's ceiling the
    # descents on those equal times part (seeds 408 and 3830: times equal to 1e-5, paths 1.09 and 1.64 cells
    # apart; of seeds 0 to 499 only 408 parts by more than a cell)
    assert _gap(fast.path.points_ijk, whole.path.points_ijk) <= 2.0


def test_a_fine_gap_the_coarse_grid_sees_open_is_flown_and_a_closed_wall_is_refused():
    h = np.full((40, 30), 5.0)
    h[20, :] = 190.0  # a wall up to the top layer's centre: the top layer is free, but a coarse block sees no way
    h[20, 10] = 150.0  # ... and one fine gap to it
    grid = grid_from_heightmap(h, 10.0, 20)
    w = velocity_map(grid)
    assert corridor_mask(w, (5, 5, 10), (35, 5, 10), grid.cell_m) is not None  # the block mean leaves it open
    occ = grid.occupied.copy()
    occ[20] = True  # closed to the top
    closed = Grid(occ, grid.cell_m)
    assert corridor_time(velocity_map(closed), closed.occupied, (5, 5, 10), (35, 5, 10), closed.cell_m) is None
    with pytest.raises(PlanningError, match="enclosed"):  # and the whole map says why
        plan(closed, (5, 5, 10), (35, 5, 10))
    r = plan(grid, (5, 5, 10), (35, 5, 10))
    assert r.path.points_ijk[:, 2].max() >= 14  # over the gap
