import numpy as np
import pytest
from hypothesis import given, strategies as st

from planner.errors import PlanningError
from planner.grid import Grid, grid_from_heightmap
from planner.scenarios import PAPER_GOAL_IJK, PAPER_SHAPE, PAPER_START_IJK, paper_scenario


@given(
    cell=st.floats(0.1, 100.0),
    origin=st.tuples(*[st.floats(-1e4, 1e4)] * 3),
    pts=st.lists(st.tuples(*[st.floats(-5, 200)] * 3), min_size=1, max_size=20),
)
def test_index_enu_round_trip(cell, origin, pts):
    g = Grid(np.zeros((4, 3, 2), bool), cell, origin)
    p = np.array(pts)
    back = g.enu_to_index(g.index_to_enu(p))
    assert np.allclose(back, p, atol=1e-6 * max(1.0, np.abs(p).max()))


def test_cell_centre_and_holding_cell():
    g = Grid(np.zeros((4, 3, 2), bool), 15.0, (100.0, 200.0, 0.0))
    assert np.allclose(g.index_to_enu([1, 2, 0]), [100 + 22.5, 200 + 37.5, 7.5])
    assert g.enu_to_cell([100 + 29.9, 200 + 30.0, 14.9]).tolist() == [1, 2, 0]


def test_surface_from_heightmap():
    h = np.array([[0.0, 20.0], [44.0, 5.0]])
    g = grid_from_heightmap(h, 10.0, 6)
    # centres at 5, 15, 25, ...: a cell is ground when its centre is at or below the ground.
    assert g.surface.tolist() == [[0, 1], [3, 0]]
    assert g.surface_at(1, 0) == 3
    assert g.occupied[1, 0, :4].all() and not g.occupied[1, 0, 4:].any()
    assert g.ground_top_m(np.array([1.0, 0.0, 5.0])) == pytest.approx(40.0)


@pytest.mark.parametrize("heights, cell, nz, words", [
    (np.array([[1.0, np.nan]]), 10.0, 5, "NaN"),
    (np.array([[1.0, 60.0]]), 10.0, 5, "vertical extent"),
    (np.array([[1.0, -3.0]]), 10.0, 5, "below the grid's floor"),
    (np.zeros((0, 3)), 10.0, 5, "non-empty"),
    (np.zeros((2, 2)), 0.0, 5, "cell size"),
    (np.zeros((2, 2)), -1.0, 5, "cell size"),
    (np.zeros((2, 2)), 10.0, 0, "at least one layer"),
])
def test_bad_heightmaps(heights, cell, nz, words):
    with pytest.raises(PlanningError, match=words):
        grid_from_heightmap(heights, cell, nz)


def test_empty_grid_refused():
    with pytest.raises(PlanningError, match="empty"):
        Grid(np.zeros((0, 4, 4), bool), 1.0)


def test_paper_scenario_matches_the_paper():
    sc = paper_scenario()
    g = sc.grid
    assert g.shape == PAPER_SHAPE and g.cell_m == 15.0
    assert sc.start_ijk == PAPER_START_IJK and sc.goal_ijk == PAPER_GOAL_IJK
    assert g.is_free(sc.start_ijk) and g.is_free(sc.goal_ijk)
    # Two lateral mountains north and south of the route, higher than the fissure between them.
    fissure = g.surface[60:85, 40].max()
    assert g.surface[60:85, 15:28].max() > fissure + 10
    assert g.surface[60:85, 52:68].max() > fissure + 10
    # Seeded: the same terrain every time; uneven: many distinct heights.
    assert np.array_equal(paper_scenario().grid.occupied, g.occupied)
    assert len(np.unique(g.surface)) > 15
