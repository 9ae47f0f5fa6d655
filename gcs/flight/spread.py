"""Transfers for vehicles that stand close together: climb one after another to staggered heights,
cross to above their starts each at its own height, then go down to the starts, so that no two
vehicles more than :data:`NEAR_GROUND_M` above their homes are ever closer than the safe distance;
each height as near the vehicle's own need as the stagger allows (a spread-out no longer than it must be).

Everything in the plan's ENU grid frame (z up), as timed rest-to-rest legs; all the vehicles' transfers
end together, where the formation's trajectories begin.

Why this order: two vehicles climbing side by side at the same speed stay side by side, and two
climbing one after another with the same profile keep the height the first one gained before the
second started. So the first to climb goes highest (the one that must cross highest), the next starts
once the first is ``NEAR_GROUND_M + safe`` higher, and stops at least a safe distance below it; crossing at distinct heights
keeps them apart whatever their paths; the descents over the starts are apart horizontally (or
made one after another when the starts are not).

A flight that streams the legs on one clock may also cross low, at the hover height, and climb under
the starts (:mod:`gcs.flight.spread_timed`), where the ground lets it (:func:`low_ways_allowed`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gcs.flight.transfer import TransferLimits, trapezoid_min_s, trapezoid_profile
from planner.formation import FormationPlan
from planner.grid import Grid
from planner.metrics import least_separation
from planner.trajectory import Trajectory

#: Below this height above its home a vehicle is taking off or landing: separation is not asked of it.
NEAR_GROUND_M = 12.0
SAMPLE_S = 0.1


@dataclass(frozen=True)
class Leg:
    """One rest-to-rest leg from ``a`` to ``b`` (ENU ``(3,)``) starting at ``t0_s``, lasting ``duration_s``,
    accelerating and braking at ``accel_mps2``."""

    a: np.ndarray
    b: np.ndarray
    t0_s: float
    duration_s: float
    accel_mps2: float
    #: A crossing at the vehicle's hover height, under the plan's clearance, over ground no higher than
    #: its home's (:func:`low_way_allowed`): below NEAR_GROUND_M, where separation is not asked of it.
    low: bool = False

    @property
    def end_s(self) -> float:
        """When the leg ends."""
        return self.t0_s + self.duration_s


def _leg(a, b, t0_s: float, profile: tuple[float, float], low: bool = False) -> Leg:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return Leg(a, b, t0_s, trapezoid_min_s(float(np.linalg.norm(b - a)), *profile), profile[1], low)


def crossings(legs: list[Leg]) -> list[Leg]:
    """The legs of one vehicle's transfer that move it across (not straight up or down)."""
    return [leg for leg in legs if np.linalg.norm((leg.b - leg.a)[:2]) > 1e-9]


def highest_z_m(legs: list[Leg]) -> float:
    """The highest point (grid ENU z) of one vehicle's transfer."""
    return max(max(leg.a[2], leg.b[2]) for leg in legs)


def vertical_profile(from_z_m: float, to_z_m: float, limits: TransferLimits) -> tuple[float, float]:
    """The profile of a vertical leg: ``limits.down`` going down, ``limits.up`` otherwise."""
    return limits.down if to_z_m < from_z_m else limits.up


def _climb_delay_s(gain_m: float, up: tuple[float, float]) -> float:
    """Time for a climb (rest to rest within ``up``: top speed, acceleration) to gain ``gain_m``, as its
    profile runs."""
    vmax, amax = up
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


def plan_spread(ups_enu: np.ndarray, starts_enu: np.ndarray, floors_z_m: np.ndarray, safe_m: float,
                limits: TransferLimits = TransferLimits()) -> list[list[Leg]]:
    """Each vehicle's legs from ``ups_enu[k]`` (hovering over its home after take-off) to ``starts_enu[k]``:
    climb, cross, go down. When their ways cross or run close (:func:`paths_apart`), they climb one after
    another, the one that needs to cross highest first (:func:`climb_order`), each to its own floor unless
    that is less than ``safe_m`` below the one climbing before it (:func:`staggered_heights`); otherwise
    all climb together, each to its own floor. ``floors_z_m (n,)``: each vehicle's least crossing height
    (:func:`crossing_floors_z`). All legs are timed within ``limits``; the last ones end together."""
    n = len(ups_enu)
    stagger = not paths_apart(ups_enu, starts_enu, safe_m)
    floors = np.asarray(floors_z_m, dtype=float)
    order = climb_order(floors) if stagger else list(range(n))
    heights = staggered_heights(floors, order, safe_m) if stagger else floors
    legs: list[list[Leg]] = [[] for _ in range(n)]
    t_climb = 0.0
    for i, k in enumerate(order):
        top = np.array([ups_enu[k][0], ups_enu[k][1], max(heights[k], ups_enu[k][2])])
        climb = _leg(ups_enu[k], top, t_climb, limits.up)
        legs[k].append(climb)
        if stagger and i + 1 < n:  # the next may start once this one is NEAR_GROUND_M + safe above it
            below = max(0.0, float(ups_enu[order[i + 1]][2] - ups_enu[k][2]))  # the next hovers higher
            t_climb += min(climb.duration_s, _climb_delay_s(NEAR_GROUND_M + safe_m + 2.0 + below, limits.up))
        over = np.array([starts_enu[k][0], starts_enu[k][1], top[2]])
        legs[k].append(_leg(top, over, climb.end_s, limits.across))
    t_down = max(l[-1].end_s for l in legs)
    apart = starts_apart(starts_enu, safe_m)
    for k in sorted(range(n), key=lambda k: heights[k]):  # one after another: the lowest first
        legs[k].append(_leg(legs[k][-1].b, starts_enu[k], t_down,
                            vertical_profile(legs[k][-1].b[2], starts_enu[k][2], limits)))
        if not apart:
            t_down = legs[k][-1].end_s
    return legs


def alone_transfer_s(floor_z_m: float, up_enu: np.ndarray, start_enu: np.ndarray,
                     limits: TransferLimits = TransferLimits()) -> float:
    """One vehicle's transfer if it flew alone: climb to its floor, cross, go down to its start, each leg
    at its least time within ``limits`` (what a spread-out of many is measured against)."""
    return (trapezoid_min_s(max(floor_z_m - float(up_enu[2]), 0.0), *limits.up)
            + trapezoid_min_s(float(np.linalg.norm((np.asarray(start_enu) - up_enu)[:2])), *limits.across)
            + trapezoid_min_s(max(floor_z_m - float(start_enu[2]), 0.0), *limits.down))


def climb_order(floors_z_m: np.ndarray) -> list[int]:
    """The order of a staggered climb: the vehicle that must cross highest first (it climbs longest, and
    the ones after it stop below it), ties by index."""
    return sorted(range(len(floors_z_m)), key=lambda k: (-float(floors_z_m[k]), k))


def staggered_heights(floors_z_m: np.ndarray, order: list[int], safe_m: float) -> np.ndarray:
    """``(n,)`` crossing heights for a climb in ``order``: each vehicle at its own floor, raised where
    needed so that each is at least ``safe_m`` below the one climbing before it (from the last up: no
    vehicle climbs higher than its floor and the ones after it ask). Distinct heights keep crossings apart
    whatever their ways, and a vehicle that needs not climb high does not (it would only come down again)."""
    heights = np.asarray(floors_z_m, dtype=float).copy()
    for i in range(len(order) - 2, -1, -1):
        heights[order[i]] = max(heights[order[i]], heights[order[i + 1]] + safe_m)
    return heights


def leg_states(legs: list[Leg], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity ``(len(t), 3)`` of one vehicle flying ``legs`` at times ``t``: at rest at the
    first leg's start before it, between legs, and at the last one's end after it."""
    p = np.repeat(legs[0].a[None, :], len(t), axis=0)
    v = np.zeros((len(t), 3))
    for leg in legs:
        length = float(np.linalg.norm(leg.b - leg.a))
        u = (leg.b - leg.a) / length if length > 0 else np.zeros(3)
        during = (t >= leg.t0_s) & (t <= leg.end_s)
        s, ds = trapezoid_profile(t[during] - leg.t0_s, length, leg.duration_s, leg.accel_mps2)
        p[during] = leg.a + s[:, None] * u
        v[during] = ds[:, None] * u
        p[t > leg.end_s] = leg.b
        v[t > leg.end_s] = 0.0
    return p, v


def spread_trajectories(legs: list[list[Leg]]) -> list[Trajectory]:
    """The legs as trajectories on one clock: at rest between legs, all ending at the latest leg's end."""
    end = max(l[-1].end_s for l in legs)
    t = np.arange(0.0, end + SAMPLE_S / 2, SAMPLE_S)
    if t[-1] < end:
        t = np.append(t, end)
    return [Trajectory(t, *leg_states(vehicle_legs, t)) for vehicle_legs in legs]


def segment_points(a: np.ndarray, b: np.ndarray, step_m: float) -> np.ndarray:
    """Points ``(m, 3)`` from ``a`` to ``b`` (both included) at most ``step_m`` apart."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step_m)) + 1)
    return a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]


def crossing_floors_z(grid: Grid, ups_enu: np.ndarray, starts_enu: np.ndarray, clearance_m: float,
                      above_start: bool = True) -> np.ndarray:
    """``(n,)`` the least height (grid ENU z) at which each vehicle may cross from above its home to above
    its start: not below either end (``above_start`` False: not below its hover height, then climbing to
    its start over it), and ``clearance_m`` over the ground all along its way."""
    out = (np.maximum(starts_enu[:, 2], ups_enu[:, 2]) if above_start else ups_enu[:, 2]).astype(float)
    for k, (a, b) in enumerate(zip(ups_enu, starts_enu)):
        flat_b = np.array([b[0], b[1], a[2]])  # sampled by horizontal distance
        pts = segment_points(a, flat_b, grid.cell_m / 2)
        cells = np.clip(grid.enu_to_cell(pts), 0, np.array(grid.shape) - 1)
        out[k] = max(out[k], float(grid.ground_top_m(cells).max()) + clearance_m)
    return out


def low_ways_allowed(grid: Grid, ups_enu: np.ndarray, starts_enu: np.ndarray) -> np.ndarray:
    """``(n,)`` whether each vehicle may cross to under its start at its hover height (``ups_enu (n, 3)``):
    where the ground all along its way and within a sidestep of it (``spread_timed.SIDESTEP_M``, either
    side), and under its start, is no higher than under its home by the plan's grid (the way is then as
    high above the ground as the vehicle hovers after take-off); on PX4 SITL's flat ground, always."""
    from gcs.flight.spread_timed import SIDESTEP_M

    out = np.zeros(len(ups_enu), dtype=bool)
    top = np.array(grid.shape) - 1
    for k, (a, b) in enumerate(zip(ups_enu, starts_enu)):
        b_low = np.array([b[0], b[1], a[2]])
        way = (b_low - a)[:2]
        left = np.array([-way[1], way[0], 0.0]) / max(float(np.linalg.norm(way)), 1e-9)
        home = grid.ground_top_m(np.clip(grid.enu_to_cell(a[None, :]), 0, top))[0]
        ok = True
        for off in (0.0, SIDESTEP_M, -SIDESTEP_M):
            pts = segment_points(a + off * left, b_low + off * left, grid.cell_m / 4)
            cells = grid.enu_to_cell(pts)
            inside = np.all((cells[:, :2] >= 0) & (cells[:, :2] < np.array(grid.shape[:2])), axis=1)
            ok = ok and bool(inside.all() and grid.ground_top_m(np.clip(cells, 0, top)).max() <= home + 1e-6)
        out[k] = ok
    return out


#: Metres added to the plan's safe distance between staggered heights (the watch's bound stays the plan's):
#: what a vehicle below may still close in while the spread-out holds for it (gcs.flight.plan_clock).
SAFE_MARGIN_M = 4.0


def plan_transfers(plan: FormationPlan, ups_enu: np.ndarray, timed: bool = True) -> list[list[Leg]]:
    """The spread transfers of ``plan``'s vehicles from ``ups_enu (n, 3)`` (hovering after take-off) to
    their trajectories' starts (:func:`plan_spread_out`), crossing with the plan's clearance, kept apart by
    its safe distance, within the plan's limits (the vehicles' own once the preflight has read them)."""
    g, p = plan.grid, plan.params
    starts = np.array([tr.position_enu_m[0] for tr in plan.trajectories])
    under = crossing_floors_z(g, ups_enu, starts, p.min_clearance_cells * g.cell_m, above_start=False)
    floors = np.maximum(under, starts[:, 2])  # crossing_floors_z's above_start, without sampling the ways again
    return plan_spread_out(ups_enu, starts, floors, p.safe_distance_cells * g.cell_m + SAFE_MARGIN_M,
                           TransferLimits.within(p.limits), timed, low_ways_allowed(g, ups_enu, starts), under)


def plan_spread_out(ups_enu: np.ndarray, starts_enu: np.ndarray, floors_z_m: np.ndarray, safe_m: float,
                    limits: TransferLimits = TransferLimits(), timed: bool = True,
                    low_allowed: np.ndarray | None = None, under_floors_z_m: np.ndarray | None = None) -> list[list[Leg]]:
    """:func:`plan_spread`'s legs, or with ``timed`` (legs flown on one clock: offboard) those of
    :func:`gcs.flight.spread_timed.plan_spread_timed`, apart in time as well as height, when their ways
    cross and that plan is checked (every 0.1 s) to keep them ``safe_m`` apart once they climb.
    ``low_allowed (n,)``: which vehicles' ground lets them cross low (:func:`low_ways_allowed`; default none);
    ``under_floors_z_m (n,)``: the least crossing heights below the starts (``crossing_floors_z`` with
    ``above_start`` False), tried by the timed plan too (cross under the others' starts, climb to one's own)."""
    from gcs.flight.spread_timed import plan_spread_timed

    if timed and not paths_apart(ups_enu, starts_enu, safe_m):
        legs = plan_spread_timed(ups_enu, starts_enu, floors_z_m, safe_m, limits, low_allowed, under_floors_z_m)
        hover_z = np.asarray(ups_enu, float)[:, 2] + 0.5 - NEAR_GROUND_M  # "near the ground" = not yet climbing
        if legs is not None and least_separation_above_ground(spread_trajectories(legs), hover_z) >= safe_m:
            return legs
    return plan_spread(ups_enu, starts_enu, floors_z_m, safe_m, limits)


#: How far (m) a vehicle may hover from where the preflight planned the spread-out from (its home, the take-off
#: height up) for that spread-out to be flown as planned: more than the 1.5 m short of the take-off height at
#: which the take-off counts as done, so that a vehicle still climbing the last metres qualifies.
SETTLE_WITHIN_M = 2.0


@dataclass(frozen=True)
class PlannedSpread:
    """The preflight's spread-out: ``legs`` (as :func:`plan_transfers`) from ``ups_enu (n, 3)``, where it
    planned the vehicles to hover after take-off (grid ENU), within ``limits``."""

    ups_enu: np.ndarray
    legs: list[list[Leg]]
    limits: TransferLimits

    @property
    def duration_s(self) -> float:
        """How long the spread-out takes, with the longest settle :func:`settled_legs` may add."""
        return max(l[-1].end_s for l in self.legs) + trapezoid_min_s(SETTLE_WITHIN_M, *_settle_profile(self.limits))


def _settle_profile(limits: TransferLimits) -> tuple[float, float]:
    """The slowest of the profiles across, up and down: a settle leg moves a little every way."""
    return (min(limits.across[0], limits.up[0], limits.down[0]), min(limits.across[1], limits.up[1], limits.down[1]))


def settled_legs(spread: PlannedSpread, hovers_enu: np.ndarray) -> list[list[Leg]] | None:
    """The preflight's legs flown from where the vehicles hover, ``hovers_enu (n, 3)``: each first settles in
    a straight leg to where the preflight planned it to hover, and every planned leg follows later by the
    longest settle, all on one clock, so the legs keep the separation the preflight checked. While settling
    each vehicle stays within its gap of its planned hover point, near the ground as it hovers. None when a
    vehicle hovers farther than :data:`SETTLE_WITHIN_M` from its planned point (search the spread-out again
    from where they are; a hundred's takes minutes, which the vehicles would hover through)."""
    hovers = np.asarray(hovers_enu, dtype=float)
    if hovers.shape != spread.ups_enu.shape or np.linalg.norm(hovers - spread.ups_enu, axis=1).max() > SETTLE_WITHIN_M:
        return None
    settle = [_leg(h, u, 0.0, _settle_profile(spread.limits)) for h, u in zip(hovers, spread.ups_enu)]
    later = max(leg.end_s for leg in settle)
    return [[first] + [replace(leg, t0_s=leg.t0_s + later) for leg in legs] for first, legs in zip(settle, spread.legs)]


def least_separation_above_ground(trajs: list[Trajectory], homes_z_m: np.ndarray) -> float:
    """The least distance between two vehicles both more than NEAR_GROUND_M above their homes (inf if never)."""
    p = np.stack([tr.position_enu_m for tr in trajs]).transpose(1, 0, 2)  # (T, n, 3)
    return float(least_separation(p, p[..., 2] - np.asarray(homes_z_m)[None, :] > NEAR_GROUND_M).min())
