"""One vehicle's partial path in a crowd: the fast engine's window, widened only where it needs to be."""

import numpy as np
import pytest

import planner.partial_paths as pp
from planner.formation import Engine, FormationParams
from planner.grid import grid_from_heightmap
from planner.shapes import block


@pytest.fixture
def marches(monkeypatch):
    """The shapes of the windows every march of the test ran over, in turn."""
    shapes = []
    real = pp.travel_time

    def recorded(w, *args, **kwargs):
        shapes.append(w.shape)
        return real(w, *args, **kwargs)

    monkeypatch.setattr(pp, "travel_time", recorded)
    return shapes


def _flat_maps(nx=80, ny=80, nz=16):
    grid = grid_from_heightmap(np.full((nx, ny), 15.0), 15.0, nz)
    params = FormationParams(block(8, 60.0))
    return pp.CycleMaps(grid, params, grid), params


def test_a_goal_walled_in_by_the_others_is_refused_from_its_window_not_the_whole_map(marches):
    """Eight vehicles round a follower's partial goal close every way to it: it is unreachable, found
    from the first window (the march marches no bigger one), as the whole map would find it."""
    maps, params = _flat_maps()
    goal = np.array([40.0, 40.0, 4.0])
    ring = [goal + d for d in np.array([(a, b, c) for a in (-2, 0, 2) for b in (-2, 0, 2) for c in (-2, 0, 2)
                                        if (a, b, c) != (0, 0, 0)], float)]
    start = np.array([34.0, 40.0, 4.0])
    cells = np.rint(np.vstack([start, ring])).astype(int)
    keep = params.safe_distance_cells + 1.0
    with pytest.raises(pp.Unreachable, match="cannot reach its partial goal"):
        pp.partial_path(maps, 0, cells, start, goal, Engine.FAST, params.window_margin_cells, keep, leader=False)
    assert len(marches) == 1
    with pytest.raises(pp.Unreachable):  # the whole map: the same answer
        pp.partial_path(maps, 0, cells, start, goal, Engine.FAST, 1000, keep, leader=False)
    assert marches[1] == maps.grid.shape


def test_a_path_held_under_the_windows_top_widens_the_window_upwards_only(marches):
    """A follower's ``W`` grows with the height above the ground (no flight level in it): its path from a
    low start climbs to the window's top. The window grows upwards until the path is free of it, never
    sideways, and the path is the one the whole map gives."""
    maps, params = _flat_maps()
    start, goal = np.array([30.0, 40.0, 2.0]), np.array([36.0, 40.0, 2.0])
    cells = np.rint(np.vstack([start, [[10, 10, 2], [70, 70, 2]]])).astype(int)
    keep = params.safe_distance_cells + 1.0
    path = pp.partial_path(maps, 0, cells, start, goal, Engine.FAST, params.window_margin_cells, keep, leader=False)
    assert len(marches) > 1, "the path never reached the first window's top: no widening to check"
    assert path[:, 2].max() >= marches[0][2] - 2.0  # within a cell of the first window's top (its floor is k = 0)
    assert {s[:2] for s in marches} == {marches[0][:2]} and marches[-1][2] > marches[0][2]
    whole = pp.partial_path(maps, 0, cells, start, goal, Engine.FAST, 1000, keep, leader=False)
    assert len(whole) == len(path) and np.abs(whole - path).max() < 1e-3


def test_a_crowd_half_a_window_away_does_not_widen_a_cycles_window(marches):
    """A row of vehicles across the way, fourteen cells ahead, and their keep-out close every way at the
    vehicles' height: the whole path passes over or under them along a face of the window, which widens. A
    cycle's path ends where the vehicle's flight of the cycle does (``until_xy_cells``): the crowd is
    passed over in later cycles, from nearer; that flight is planned in the first window, one march."""
    maps, params = _flat_maps(nz=30)  # the vehicles high above the ground: W is full but near the others
    start, goal = np.array([30.0, 40.0, 14.0]), np.array([52.0, 40.0, 14.0])
    row = [[44, y, 14] for y in range(26, 55, 2)]
    cells = np.rint(np.vstack([start, row])).astype(int)
    keep = params.safe_distance_cells + 1.0
    whole = pp.partial_path(maps, 0, cells, start, goal, Engine.FAST, params.window_margin_cells, keep, leader=False)
    assert len(marches) > 1 and np.abs(whole[:, 2] - 14.0).max() >= 3.0  # past the crowd, a widened window
    marches.clear()
    cycle = pp.partial_path(maps, 0, cells, start, goal, Engine.FAST, params.window_margin_cells, keep, leader=False,
                            until_xy_cells=2.0)
    assert len(marches) == 1
    horizontal = np.linalg.norm(cycle[:, :2] - start[:2], axis=1)
    assert horizontal[-1] > 2.0 and np.all(horizontal[:-1] <= 2.0)
