import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from planner.errors import PlanningError
from planner.fm2 import FlightLevel, FM2Params, plan, velocity_map
from planner.grid import Grid, grid_from_heightmap
from planner.metrics import clearance_m, path_metrics
from planner.scenarios import paper_scenario


@pytest.fixture(scope="module")
def paper():
    return paper_scenario()


def assert_valid_path(grid, points, start, goal):
    cells = np.rint(points).astype(int)
    assert np.all(cells >= 0) and np.all(cells < np.array(grid.shape))
    assert not grid.occupied[cells[:, 0], cells[:, 1], cells[:, 2]].any(), "path enters an obstacle cell"
    assert np.array_equal(points[0], start) and np.array_equal(points[-1], goal)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps.max() <= np.sqrt(3) + 1e-9  # half-cell steps, or one discrete diagonal


@st.composite
def terrains(draw):
    nx, ny, nz = draw(st.integers(6, 24)), draw(st.integers(6, 24)), draw(st.integers(5, 14))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    cell = draw(st.sampled_from([1.0, 7.5, 15.0]))
    h = rng.uniform(0, (nz - 2) * cell, size=(nx, ny))
    if draw(st.booleans()):
        from scipy.ndimage import gaussian_filter
        h = gaussian_filter(h, 1.5)
    g = grid_from_heightmap(h, cell, nz)
    free = np.argwhere(~g.occupied)
    a, b = draw(st.lists(st.integers(0, len(free) - 1), min_size=2, max_size=2, unique=True))
    return g, tuple(free[a]), tuple(free[b])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(terrains(), st.sampled_from([0.25, 1.0, 3.0]), st.sampled_from([None, 3.0, 30.0]))
def test_path_is_valid_on_random_terrain(case, alpha, sat_cells):
    g, start, goal = case
    sat = None if sat_cells is None else sat_cells * g.cell_m
    res = plan(g, start, goal, FM2Params(alpha=alpha, saturation_m=sat))
    assert_valid_path(g, res.path.points_ijk, start, goal)


def test_path_goes_the_right_way_on_an_asymmetric_map():
    # 40 cells east, 10 north: a wall on the north half forces a detour south; x is east.
    occ = np.zeros((40, 10, 6), bool)
    occ[:, :, 0] = True
    occ[20, 4:, :] = True
    g = Grid(occ, 5.0, (1000.0, 2000.0, 0.0))
    res = plan(g, (2, 7, 3), (37, 7, 3), FM2Params(saturation_m=10.0))
    p = res.path.points_ijk
    enu = res.path.points_enu_m
    assert enu[0, 0] == pytest.approx(1000 + 2.5 * 5) and enu[-1, 0] == pytest.approx(1000 + 37.5 * 5)
    assert np.all(np.diff(p[:, 0]) > -0.2)  # eastward all along
    crossing = p[np.argmin(np.abs(p[:, 0] - 20))]
    assert crossing[1] < 4  # went round the wall's south end
    assert_valid_path(g, p, (2, 7, 3), (37, 7, 3))


def test_alpha_above_one_keeps_further_from_terrain(paper):
    g = paper.grid
    clear = {}
    for alpha in (0.25, 1.5):
        res = plan(g, paper.start_ijk, paper.goal_ijk, FM2Params(alpha=alpha, saturation_m=None))
        c = clearance_m(g, res.path.points_ijk)
        clear[alpha] = np.percentile(c, 10)
    assert clear[1.5] > clear[0.25] + 10


def test_flight_level_holds_with_defaults(paper):
    res = plan(paper.grid, paper.start_ijk, paper.goal_ijk, FM2Params(flight_level=FlightLevel(7)))
    lv = path_metrics(paper.grid, res.path.points_ijk, 7).level
    assert lv.share_within_1 >= 0.90
    assert abs(lv.mean_cells - 7) < 0.5
    assert_valid_path(paper.grid, res.path.points_ijk, paper.start_ijk, paper.goal_ijk)


def test_paper_literal_exponents_do_not_hold_the_level(paper):
    res = plan(paper.grid, paper.start_ijk, paper.goal_ijk, FM2Params(flight_level=FlightLevel.paper_literal(7)))
    lv = path_metrics(paper.grid, res.path.points_ijk, 7).level
    assert lv.share_within_1 < 0.2


@pytest.mark.parametrize("p2, band", [(64.0, 1), (64.0, 0), (1e-3, 1)])
def test_extreme_contrast_still_reaches_the_goal(paper, p2, band):
    fl = FlightLevel(7, p1=1.0, p2=p2, band_cells=band, w_max=0.25)
    res = plan(paper.grid, paper.start_ijk, paper.goal_ijk, FM2Params(flight_level=fl))
    assert_valid_path(paper.grid, res.path.points_ijk, paper.start_ijk, paper.goal_ijk)
    straight = np.linalg.norm(np.subtract(paper.goal_ijk, paper.start_ijk)) * paper.grid.cell_m
    assert res.path.length_m < 10 * straight


def test_fifteen_metre_cells_plan_as_one_metre_cells_with_scaled_saturation(paper):
    g15 = paper.grid
    g1 = Grid(g15.occupied, 1.0)
    a = plan(g15, paper.start_ijk, paper.goal_ijk, FM2Params(saturation_m=150.0))
    b = plan(g1, paper.start_ijk, paper.goal_ijk, FM2Params(saturation_m=10.0))
    assert a.path.points_ijk.shape == b.path.points_ijk.shape
    assert np.allclose(a.path.points_ijk, b.path.points_ijk, atol=1e-6)
    # Saturation in metres: 150 m on 15 m cells is 10 cells, not 150 cells.
    w = velocity_map(g15, FM2Params(saturation_m=150.0))
    assert np.isclose(w.max(), 1.0)
    k_free = np.argwhere(~g15.occupied[30, 40])[0][0]
    assert w[30, 40, k_free] == pytest.approx(1 / 10)


@pytest.mark.parametrize("start, goal, words", [
    ((30, 40, 2), (112, 40, 30), "inside terrain"),
    ((30, 40, 25), (130, 40, 30), "outside the grid"),
    ((-1, 40, 25), (112, 40, 30), "outside the grid"),
    ((30, 40, 25), (30, 40, 25), "same cell"),
])
def test_bad_endpoints(paper, start, goal, words):
    with pytest.raises(PlanningError, match=words):
        plan(paper.grid, start, goal)


def test_enclosed_goal_is_refused():
    occ = np.zeros((12, 12, 12), bool)
    occ[4:9, 4:9, 4:9] = True
    occ[5:8, 5:8, 5:8] = False
    with pytest.raises(PlanningError, match="cannot be reached"):
        plan(Grid(occ, 15.0), (1, 1, 1), (6, 6, 6))


@pytest.mark.parametrize("params, words", [
    (FM2Params(alpha=0.0), "alpha"),
    (FM2Params(alpha=-1.0), "alpha"),
    (FM2Params(saturation_m=0.0), "saturation"),
    (FM2Params(flight_level=FlightLevel(7, p1=0.0)), "exponents"),
    (FM2Params(flight_level=FlightLevel(7, p2=-2.0)), "exponents"),
])
def test_bad_parameters(paper, params, words):
    with pytest.raises(PlanningError, match=words):
        plan(paper.grid, paper.start_ijk, paper.goal_ijk, params)
