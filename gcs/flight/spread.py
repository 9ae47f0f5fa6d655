"""Transfers for vehicles that stand close together: climb one after another to staggered heights,
cross to above their starts each at its own height, then go down to the starts, so that no two
vehicles more than :data:`NEAR_GROUND_M` above their homes are ever closer than the safe distance.

Everything in the plan's ENU grid frame (z up), as timed rest-to-rest legs; all the vehicles' transfers
end together, where the formation's trajectories begin.

Why this order: two vehicles climbing side by side at the same speed stay side by side, and two
climbing one after another with the same profile keep the height the first one gained before the
second started. So the first to climb goes highest, the next starts once the first is
``NEAR_GROUND_M + safe`` higher, and stops a safe distance below it; crossing at distinct heights
keeps them apart whatever their paths; the descents over the starts are apart horizontally (or
made one after another when the starts are not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.flight.transfer import TRANSFER_ACROSS, TRANSFER_DOWN, TRANSFER_UP, trapezoid_min_s, trapezoid_profile
from planner.formation import FormationPlan
from planner.grid import Grid
from planner.metrics import least_separation
from planner.trajectory import Trajectory

#: Below this height above its home a vehicle is taking off or landing: separation is not asked of it.
NEAR_GROUND_M = 12.0
SAMPLE_S = 0.1


@dataclass(frozen=True)
class Leg:
    """One rest-to-rest leg from ``a`` to ``b`` (ENU ``(3,)``) starting at ``t0_s``, lasting ``duration_s``."""

    a: np.ndarray
    b: np.ndarray
    t0_s: float
    duration_s: float

    @property
    def end_s(self) -> float:
        """When the leg ends."""
        return self.t0_s + self.duration_s


def _leg(a, b, t0_s: float, limits) -> Leg:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return Leg(a, b, t0_s, trapezoid_min_s(float(np.linalg.norm(b - a)), *limits))


def _climb_delay_s(gain_m: float) -> float:
    """Time for a climb (rest to rest within TRANSFER_UP) to gain ``gain_m``, as its profile runs."""
    vmax, amax = TRANSFER_UP
    t_acc = vmax / amax
    d_acc = 0.5 * amax * t_acc ** 2
    return float(np.sqrt(2 * gain_m / amax)) if gain_m <= d_acc else t_acc + (gain_m - d_acc) / vmax


def paths_apart(ups_enu: np.ndarray, starts_enu: np.ndarray, safe_m: float, samples: int = 64) -> bool:
    """True when every two vehicles' ways from above their homes to above their starts stay ``safe_m``
    apart horizontally wherever each of them is (then they may climb and cross together)."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    ways = [a[None, :2] + t * (b - a)[None, :2] for a, b in zip(ups_enu, starts_enu)]
    return all(np.min(np.linalg.norm(ways[a][:, None, :] - ways[b][None, :, :], axis=2)) >= safe_m
               for a in range(len(ways)) for b in range(a + 1, len(ways)))


def starts_apart(starts_enu: np.ndarray, safe_m: float) -> bool:
    """True when every two starts are ``safe_m`` apart horizontally (then the vehicles may go down together)."""
    flat = np.column_stack([starts_enu[:, :2], np.zeros(len(starts_enu))])
    return len(starts_enu) < 2 or float(least_separation(flat)) >= safe_m


def plan_spread(ups_enu: np.ndarray, starts_enu: np.ndarray, floors_z_m: np.ndarray, safe_m: float) -> list[list[Leg]]:
    """Each vehicle's legs from ``ups_enu[k]`` (hovering over its home after take-off) to ``starts_enu[k]``.
    When their ways cross or run close (:func:`paths_apart`), vehicle 0 climbs first and highest, to
    ``max(floors_z_m) + (n - 1) * safe``, vehicle ``k`` to ``safe`` less than the one before; otherwise
    all climb together, each to its own floor. ``floors_z_m (n,)``: each vehicle's least crossing height
    (:func:`crossing_floors_z`). All legs are timed; the last ones end together."""
    n = len(ups_enu)
    stagger = not paths_apart(ups_enu, starts_enu, safe_m)
    floors = np.asarray(floors_z_m, dtype=float)
    heights = floors.max() + (n - 1 - np.arange(n)) * safe_m if stagger else floors
    legs: list[list[Leg]] = [[] for _ in range(n)]
    t_climb = 0.0
    for k in range(n):
        top = np.array([ups_enu[k][0], ups_enu[k][1], max(heights[k], ups_enu[k][2])])
        climb = _leg(ups_enu[k], top, t_climb, TRANSFER_UP)
        legs[k].append(climb)
        if stagger and k + 1 < n:  # the next may start once this one is NEAR_GROUND_M + safe above it
            t_climb += min(climb.duration_s, _climb_delay_s(NEAR_GROUND_M + safe_m + 2.0))
        over = np.array([starts_enu[k][0], starts_enu[k][1], top[2]])
        legs[k].append(_leg(top, over, climb.end_s, TRANSFER_ACROSS))
    t_down = max(l[-1].end_s for l in legs)
    apart = starts_apart(starts_enu, safe_m)
    for k in sorted(range(n), key=lambda k: heights[k]):  # one after another: the lowest first
        legs[k].append(_leg(legs[k][-1].b, starts_enu[k], t_down, TRANSFER_DOWN if starts_enu[k][2] < legs[k][-1].b[2]
                            else TRANSFER_UP))
        if not apart:
            t_down = legs[k][-1].end_s
    return legs


def spread_trajectories(legs: list[list[Leg]]) -> list[Trajectory]:
    """The legs as trajectories on one clock: at rest between legs, all ending at the latest leg's end."""
    end = max(l[-1].end_s for l in legs)
    t = np.arange(0.0, end + SAMPLE_S / 2, SAMPLE_S)
    if t[-1] < end:
        t = np.append(t, end)
    out = []
    for vehicle_legs in legs:
        p = np.repeat(vehicle_legs[0].a[None, :], len(t), axis=0)
        v = np.zeros((len(t), 3))
        for leg in vehicle_legs:
            length = float(np.linalg.norm(leg.b - leg.a))
            u = (leg.b - leg.a) / length if length > 0 else np.zeros(3)
            during = (t >= leg.t0_s) & (t <= leg.end_s)
            s, ds = trapezoid_profile(t[during] - leg.t0_s, length, leg.duration_s, _accel(leg))
            p[during] = leg.a + s[:, None] * u
            v[during] = ds[:, None] * u
            p[t > leg.end_s] = leg.b
            v[t > leg.end_s] = 0.0
        out.append(Trajectory(t, p, v))
    return out


def _accel(leg: Leg) -> float:
    d = leg.b - leg.a
    if np.linalg.norm(d[:2]) >= abs(d[2]):
        return TRANSFER_ACROSS[1]
    return (TRANSFER_UP if d[2] > 0 else TRANSFER_DOWN)[1]


def segment_points(a: np.ndarray, b: np.ndarray, step_m: float) -> np.ndarray:
    """Points ``(m, 3)`` from ``a`` to ``b`` (both included) at most ``step_m`` apart."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step_m)) + 1)
    return a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]


def crossing_floors_z(grid: Grid, ups_enu: np.ndarray, starts_enu: np.ndarray, clearance_m: float) -> np.ndarray:
    """``(n,)`` the least height (grid ENU z) at which each vehicle may cross from above its home to above
    its start: not below either end, and ``clearance_m`` over the ground all along its way."""
    out = np.maximum(starts_enu[:, 2], ups_enu[:, 2]).astype(float)
    for k, (a, b) in enumerate(zip(ups_enu, starts_enu)):
        flat_b = np.array([b[0], b[1], a[2]])  # sampled by horizontal distance
        pts = segment_points(a, flat_b, grid.cell_m / 2)
        cells = np.clip(grid.enu_to_cell(pts), 0, np.array(grid.shape) - 1)
        out[k] = max(out[k], float(grid.ground_top_m(cells).max()) + clearance_m)
    return out


#: Metres added to the plan's safe distance between staggered heights (the watch's bound stays the plan's).
SAFE_MARGIN_M = 2.0


def plan_transfers(plan: FormationPlan, ups_enu: np.ndarray) -> list[list[Leg]]:
    """The spread transfers of ``plan``'s vehicles from ``ups_enu (n, 3)`` (hovering after take-off) to
    their trajectories' starts, crossing with the plan's clearance, staggered by its safe distance."""
    g, p = plan.grid, plan.params
    starts = np.array([tr.position_enu_m[0] for tr in plan.trajectories])
    floors = crossing_floors_z(g, ups_enu, starts, p.min_clearance_cells * g.cell_m)
    return plan_spread(ups_enu, starts, floors, p.safe_distance_cells * g.cell_m + SAFE_MARGIN_M)


def least_separation_above_ground(trajs: list[Trajectory], homes_z_m: np.ndarray) -> float:
    """The least distance between two vehicles both more than NEAR_GROUND_M above their homes (inf if never)."""
    p = np.stack([tr.position_enu_m for tr in trajs]).transpose(1, 0, 2)  # (T, n, 3)
    return float(least_separation(p, p[..., 2] - np.asarray(homes_z_m)[None, :] > NEAR_GROUND_M).min())
