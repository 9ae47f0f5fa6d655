"""Geometry along a route (pure): arc lengths, points and directions at a length, the heading a
formation-size ahead, and turning towards it at a bounded rate. Points are ``(N, 3)`` rows."""

from __future__ import annotations

import numpy as np

def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative length ``(N,)`` along points ``(N, 3)``, 0 first."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def point_at(points: np.ndarray, s: np.ndarray, at: float) -> np.ndarray:
    at = float(np.clip(at, 0.0, s[-1]))
    i = int(np.searchsorted(s, at, side="right")) - 1
    if i >= len(points) - 1:
        return points[-1].copy()
    w = (at - s[i]) / max(s[i + 1] - s[i], 1e-12)
    return (1 - w) * points[i] + w * points[i + 1]


def direction_xy(points: np.ndarray, s: np.ndarray, at: float, span: float = 2.0) -> np.ndarray:
    """Unit x-y direction of travel along ``points`` (arc lengths ``s``) at ``at``, over +-``span``."""
    a, b = point_at(points, s, at - span), point_at(points, s, at + span)
    d = (b - a)[:2]
    n = np.linalg.norm(d)
    return d / n if n > 1e-9 else np.array([1.0, 0.0])


def horizontal_arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative x-y length ``(N,)`` along points ``(N, 3)``, 0 first (climbs and descents add nothing)."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1))])


def heading_ahead_xy(points: np.ndarray, s: np.ndarray, sh: np.ndarray, at: float, ahead_cells: float) -> np.ndarray | None:
    """Unit x-y direction from the route's point at arc length ``at`` to the point ``ahead_cells``
    further along it horizontally (``s``, ``sh``: its 3-D and horizontal arc lengths); looking back
    instead near the end; None when the route has no horizontal extent there."""
    p = point_at(points, s, at)[:2]
    h = float(np.interp(at, s, sh))
    for target in (min(h + ahead_cells, sh[-1]), max(h - ahead_cells, 0.0)):
        q = np.array([np.interp(target, sh, points[:, 0]), np.interp(target, sh, points[:, 1])])
        d = (q - p) if target >= h else (p - q)
        n = float(np.linalg.norm(d))
        if n > 0.5:
            return d / n
    return None


def turn_towards(current: np.ndarray, target: np.ndarray | None, max_turn_rad: float) -> np.ndarray:
    """``current`` (unit x-y) turned towards ``target`` by at most ``max_turn_rad``."""
    if target is None:
        return current
    a = np.arctan2(current[1], current[0])
    delta = (np.arctan2(target[1], target[0]) - a + np.pi) % (2 * np.pi) - np.pi
    a += float(np.clip(delta, -max_turn_rad, max_turn_rad))
    return np.array([np.cos(a), np.sin(a)])


def point_segment_distance_2d(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point ``p`` to the segment ``a``-``b`` (x-y, ``(2,)`` each)."""
    ab = b - a
    w = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-18), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + w * ab)))


def segment_distance_2d(a1: np.ndarray, a2: np.ndarray, b1: np.ndarray, b2: np.ndarray) -> float:
    """Least distance between the segments ``a1``-``a2`` and ``b1``-``b2`` (x-y, ``(2,)`` each; a segment
    may be a point): 0 where they cross."""
    a1, a2, b1, b2 = (np.asarray(v, float)[:2] for v in (a1, a2, b1, b2))

    def side(p, q, r):  # the sign of the turn p -> q -> r
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    d1, d2, d3, d4 = side(b1, b2, a1), side(b1, b2, a2), side(a1, a2, b1), side(a1, a2, b2)
    if d1 * d2 < 0 and d3 * d4 < 0:
        return 0.0
    return min(point_segment_distance_2d(a1, b1, b2), point_segment_distance_2d(a2, b1, b2),
               point_segment_distance_2d(b1, a1, a2), point_segment_distance_2d(b2, a1, a2))
