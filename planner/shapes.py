"""Formation shapes: where each follower should be, in the leader's frame (pure).

Every shape reduces to nominal offsets ``(forward, left, up)`` in cells about the leader (or the
virtual leader of a swarm). Equations (1)-(2) of the paper scale the lateral offset by
``B = 2 - W_i`` read at the follower's own position (paper-notes: eq. (2) printed ``W_1`` for
both followers; each follower uses its own). The polygon's ``B`` scales its lateral (``u``)
component too, "the safety margin in perpendicular direction" (the printed formula puts it on
the cosine, the text says perpendicular: we follow the text, so a triangle is a 3-gon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import PlanningError
from planner.metrics import pairwise_distances


@dataclass(frozen=True)
class Shape:
    """A formation: nominal offsets of the followers in the leader's frame.

    Attributes:
        offsets_cells: ``(n_followers, 3)`` (forward along ``v``, left along ``u``, up) in cells.
        has_leader: False for a swarm, whose leader is virtual (flies the path, is no vehicle).
        name: how the shape is called in reports.
    """

    offsets_cells: np.ndarray
    has_leader: bool = True
    name: str = "offsets"

    def __post_init__(self) -> None:
        o = np.asarray(self.offsets_cells, dtype=float)
        if o.ndim != 2 or o.shape[1] != 3:
            raise PlanningError(f"formation offsets must be (n, 3) forward, left, up; got shape {o.shape}")
        if not np.all(np.isfinite(o)):
            raise PlanningError("formation offsets must be finite numbers")
        if len(o) == 0 and not self.has_leader:
            raise PlanningError("a swarm needs at least one vehicle")
        if len(o) + self.has_leader > MAX_VEHICLES:
            raise PlanningError(f"a formation of {len(o) + self.has_leader} vehicles: at most {MAX_VEHICLES} "
                                "(MAVLink's system ids)")
        object.__setattr__(self, "offsets_cells", o)

    @property
    def n_followers(self) -> int:
        """Followers (every vehicle of a swarm)."""
        return len(self.offsets_cells)

    @property
    def n_vehicles(self) -> int:
        """Vehicles flown: the followers, plus the leader unless it is virtual."""
        return self.n_followers + (1 if self.has_leader else 0)

    def partial_goals_xy(self, leader_xy, v_xy, b) -> np.ndarray:
        """``(n_followers, 2)`` x-y partial goals: ``P_l + f v + B l u`` with ``u`` = ``v`` turned left."""
        v = np.asarray(v_xy, dtype=float)
        u = np.array([-v[1], v[0]])
        f, l = self.offsets_cells[:, 0:1], self.offsets_cells[:, 1:2]
        return np.asarray(leader_xy, dtype=float)[None, :] + f * v[None, :] + (np.asarray(b, dtype=float)[:, None] * l) * u[None, :]

    def width_cells(self) -> float:
        """Largest nominal extent (B = 1) of the formation, leader included, in cells."""
        o = self.offsets_cells
        pts = np.vstack([o[:, :2], [[0.0, 0.0]]])
        return float(pairwise_distances(pts).max())


#: The most vehicles a formation may have: MAVLink has 255 system ids, one of them the ground station's.
MAX_VEHICLES = 254


def _check_count(n, shape: str, things: str, least: int) -> int:
    """``n`` as an int when it is a whole number of ``things`` from ``least`` to what a formation may hold."""
    if not (isinstance(n, (int, float, np.integer, np.floating)) and math.isfinite(n) and int(n) == n and n >= least):
        at_least = f"at least one {things[:-1]}" if least == 1 else f"a whole number of at least {least} {things}"
        raise PlanningError(f"{shape} needs {at_least}, got {n}")
    if n > MAX_VEHICLES:
        raise PlanningError(f"{shape} may have at most {MAX_VEHICLES} {things} (MAVLink's system ids), got {n:g}")
    return int(n)


def triangle(d1_cells: float, d2_cells: float, followers: int = 2) -> Shape:
    """Equations (1)-(2): followers ``2 d1`` behind and ``d2`` to each side; more followers extend the
    wedge (row r: ``2 r d1`` behind, ``r d2`` to the side, left then right)."""
    if not (d1_cells > 0 and d2_cells > 0):
        raise PlanningError(f"triangle distances must be > 0, got d1={d1_cells}, d2={d2_cells}")
    followers = _check_count(followers, "a triangle", "followers", 1)
    rows = [((k // 2) + 1, 1 if k % 2 == 0 else -1) for k in range(followers)]
    return Shape(np.array([[-2 * d1_cells * r, side * d2_cells * r, 0.0] for r, side in rows]), True, "triangle")


def polygon(n_sides: int, radius_cells: float) -> Shape:
    """A regular n-gon of radius ``r`` with the leader at the first vertex: ``n - 1`` followers."""
    n_sides = _check_count(n_sides, "a polygon", "sides", 3)
    if not radius_cells > 0:
        raise PlanningError(f"polygon radius must be > 0, got {radius_cells}")
    k = np.arange(1, int(n_sides))
    a = 2 * math.pi * k / n_sides
    # centre r behind the leader (the first vertex)
    return Shape(np.stack([radius_cells * (np.cos(a) - 1), radius_cells * np.sin(a), np.zeros_like(a)], axis=1),
                 True, f"{int(n_sides)}-gon")


def block(n_followers: int, spacing_cells: float, columns: int | None = None) -> Shape:
    """Rows of followers behind the leader, ``columns`` across (default ``ceil(sqrt(2 n))``, wider than
    deep), ``spacing_cells`` between neighbours, each row centred on the leader's track: a compact
    shape for large formations."""
    n_followers = _check_count(n_followers, "a block", "followers", 1)
    if not spacing_cells > 0:
        raise PlanningError(f"block spacing must be > 0, got {spacing_cells}")
    n = int(n_followers)
    m = int(columns) if columns is not None else int(math.ceil(math.sqrt(2 * n)))
    if m < 1:
        raise PlanningError(f"a block needs at least one column, got {columns}")
    rows = []
    for r in range(int(math.ceil(n / m))):
        in_row = min(m, n - r * m)
        for c in range(in_row):
            rows.append([-(r + 1) * spacing_cells, ((in_row - 1) / 2 - c) * spacing_cells, 0.0])
    return Shape(np.array(rows), True, f"block of {n}")


def swarm(n_vehicles: int, radius_cells: float) -> Shape:
    """A swarm without a leader: ``n`` vehicles on a circle about a virtual leader that flies the path."""
    n_vehicles = _check_count(n_vehicles, "a swarm", "vehicles", 1)
    if not radius_cells > 0 and n_vehicles > 1:
        raise PlanningError(f"swarm radius must be > 0, got {radius_cells}")
    a = 2 * math.pi * np.arange(int(n_vehicles)) / n_vehicles
    r = radius_cells if n_vehicles > 1 else 0.0
    return Shape(np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1), False, f"swarm of {int(n_vehicles)}")


def offsets_m(offsets_m_flu, cell_m: float, has_leader: bool = True) -> Shape:
    """Any shape from offsets (forward, left, up) in metres in the leader's frame."""
    o = np.asarray(offsets_m_flu, dtype=float)
    if o.ndim != 2 or o.shape[1] != 3 or len(o) == 0:
        raise PlanningError(f"offsets must be (n >= 1, 3) forward, left, up in metres; got shape {o.shape}")
    return Shape(o / cell_m, has_leader, "offsets")
