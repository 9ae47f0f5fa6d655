"""The paper's scenario and cases: a seeded mountainous terrain with a fissure between two lateral
mountains; the formation of Case 1 (no flight level) and Case 2 (flight level 7).

Paper-notes, "Grid and axes" and "Terrain of the paper's scenario": 120 x 90 x 40 cells of 15 m;
start ``(i=30, j=40, k=25)`` and goal ``(i=112, j=40, k=30)`` (the paper's MATLAB
``(row, col, layer)`` read as ``(j, i, k)``), so the route runs east through the fissure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.fm2 import FlightLevel, FM2Params
from planner.formation_model import Engine, FormationParams
from planner.grid import Grid, grid_from_heightmap
from planner.shapes import Shape, block, polygon, triangle

PAPER_SHAPE = (120, 90, 40)
PAPER_CELL_M = 15.0
PAPER_START_IJK = (30, 40, 25)
PAPER_GOAL_IJK = (112, 40, 30)
PAPER_SEED = 2020
PAPER_INTER_UAV_CELLS = 8.0
PAPER_FLIGHT_LEVEL_CELLS = 7


@dataclass(frozen=True)
class Scenario:
    """A grid with a start and a goal (integer cell indices)."""

    name: str
    grid: Grid
    start_ijk: tuple[int, int, int]
    goal_ijk: tuple[int, int, int]


def paper_ground_cells(shape_xy: tuple[int, int] = PAPER_SHAPE[:2], seed: int = PAPER_SEED) -> np.ndarray:
    """Ground height in cells, float shape ``(nx, ny)``, of the paper-like terrain.

    Uneven ground (seeded random hills over a gentle slope) plus two lateral mountains, north and
    south of row ``j = 40``, whose flanks form a fissure at ``i`` 55..90. Coordinates are given
    on the paper's 120 x 90 plan and scale with ``shape_xy``, so a finer grid sees the same land.
    """
    nx, ny = shape_xy
    rng = np.random.default_rng(seed)
    # Plan coordinates in paper cells, whatever the resolution.
    x = (np.arange(nx) + 0.5) * (PAPER_SHAPE[0] / nx) - 0.5
    y = (np.arange(ny) + 0.5) * (PAPER_SHAPE[1] / ny) - 0.5
    X, Y = np.meshgrid(x, y, indexing="ij")
    h = 4.0 + 0.02 * X + 0.015 * Y
    for _ in range(40):
        cx, cy = rng.uniform(0, PAPER_SHAPE[0]), rng.uniform(0, PAPER_SHAPE[1])
        sx, sy = rng.uniform(4, 14, size=2)
        amp = rng.uniform(1.0, 6.0)
        h += amp * np.exp(-(((X - cx) / sx) ** 2 + ((Y - cy) / sy) ** 2) / 2)
    # The two lateral mountains and the fissure between them.
    h += 30.0 * np.exp(-(((X - 72) / 14) ** 2 + ((Y - 21) / 7) ** 2) / 2)
    h += 30.0 * np.exp(-(((X - 70) / 13) ** 2 + ((Y - 60) / 7) ** 2) / 2)
    # Ripples make the surface "rather uneven".
    h += 0.8 * np.sin(X / 3.1 + rng.uniform(0, 6)) * np.cos(Y / 2.7 + rng.uniform(0, 6))
    return np.clip(h, 1.0, PAPER_SHAPE[2] - 4)


def paper_scenario(refine: int = 1, seed: int = PAPER_SEED) -> Scenario:
    """The paper's 120 x 90 x 40 grid of 15 m cells (``refine`` = 2 gives 240 x 180 x 80 of 7.5 m)."""
    nx, ny, nz = (n * refine for n in PAPER_SHAPE)
    cell_m = PAPER_CELL_M / refine
    ground_m = paper_ground_cells((nx, ny), seed) * PAPER_CELL_M
    grid = grid_from_heightmap(ground_m, cell_m, nz)
    start = tuple(int(v * refine + (refine - 1) // 2) for v in PAPER_START_IJK)
    goal = tuple(int(v * refine + (refine - 1) // 2) for v in PAPER_GOAL_IJK)
    return Scenario("paper" if refine == 1 else f"paper-x{refine}", grid, start, goal)  # type: ignore[arg-type]


CASES = ("case1", "case2")


#: Largest polygon radius that keeps a big formation on the paper's 90-cell-wide map.
MAX_RADIUS_CELLS = 30.0


def paper_shape(followers: int = 2) -> Shape:
    """The paper's formation with inter-UAV distance 8 cells: the triangle of eq. (1) with
    ``2 d1 = d2 = 8`` cells (followers 8 cells behind and 8 to the side) for 2 followers; for more,
    the regular polygon through the leader with sides of 8 cells (radius at most 30 cells)."""
    if followers == 2:
        return triangle(PAPER_INTER_UAV_CELLS / 2, PAPER_INTER_UAV_CELLS)
    n = followers + 1
    return polygon(n, min(PAPER_INTER_UAV_CELLS / (2 * np.sin(np.pi / n)), MAX_RADIUS_CELLS))


#: Spacing of the block used beyond 4 followers (cells): the paper's inter-UAV distance would not fit.
BLOCK_SPACING_CELLS = 5.0


def shape_for(followers: int) -> Shape:
    """The shape the cases fly with ``followers``: the paper's (triangle, polygon) up to 4; beyond, a
    block of rows ``BLOCK_SPACING_CELLS`` apart (a polygon of 8-cell sides would leave the map)."""
    return paper_shape(followers) if followers <= 4 else block(followers, BLOCK_SPACING_CELLS)


#: How strongly Case 2 slows its leader while a vehicle is off its level (FormationParams.level_slowdown_gain).
LEVEL_SLOWDOWN_GAIN = 16.0


def case_params(case: str, followers: int = 2, engine: Engine = Engine.FAST, hold_level: bool = True) -> FormationParams:
    """Case 1: no flight level; Case 2: flight level 7 cells (our Algorithm 1 defaults), slowed where a
    vehicle could not hold it within its climb and descent limits (``hold_level``; False: the paper's
    constant speed)."""
    if case not in CASES:
        raise ValueError(f"unknown case {case!r}: choose case1 or case2")
    fm2 = FM2Params(flight_level=FlightLevel(PAPER_FLIGHT_LEVEL_CELLS)) if case == "case2" else FM2Params()
    gain = LEVEL_SLOWDOWN_GAIN if case == "case2" and hold_level else 0.0
    return FormationParams(shape_for(followers), fm2=fm2, engine=engine, level_slowdown_gain=gain)
