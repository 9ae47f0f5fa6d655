"""A spread-out kept apart by time as well as height: each vehicle climbs over its home to a crossing
height, crosses, and goes down to its start, leaving as early as it may without coming within the safe
distance of any vehicle already placed (searched on a 0.5 s grid, checked at every sample with a margin
for what happens between samples). Vehicles that need the same height fly at it, one after another as
the ones before clear the way, instead of being stacked a safe distance above each other (a stack of 30
reaches a kilometre).

Where the ground lets it (:func:`gcs.flight.spread.low_ways_allowed`), a vehicle may instead cross
first, at its hover height (below NEAR_GROUND_M, where separation is not asked), to under its start,
then climb there: vehicles at one spot fan out low and climb at once in their own columns, as far apart
as the formation's starts. While either of two vehicles is low they keep LOW_SEPARATION_M (or their
homes' own distance, when they stand closer), checked within every step of the search as both fly
straight (:func:`gcs.flight.spread_clearance.closest_in_steps`), a vehicle waiting at its hover point too; a low way may first
step SIDESTEP_M aside, off a line of homes it would run along; a low way that passes another's home is
placed after that one (:func:`low_order`): two vehicles low are never planned into each other. A
vehicle may also cross at the plan's clearance under the others' starts, then climb.

Only for a flight that streams the legs on one clock (offboard): a mission flight moves phase by phase
and keeps the stacked plan of :func:`gcs.flight.spread.plan_spread`, whose safety needs no timing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gcs.flight.spread_clearance import closest_in_steps, first_clear_step
from gcs.flight.spread import Leg, _leg, leg_states, vertical_profile
from gcs.flight.transfer import TransferLimits
from planner.route_geometry import segment_distance_2d

STEP_S = 0.5
#: Metres added to the safe distance at the samples: two vehicles closing at the transfer's top speeds
#: (2 x 5.6 m/s) come 2.8 m closer in half a step.
BETWEEN_SAMPLES_M = 2.8
#: Crossing heights tried for each vehicle: its floor and this many safe distances above it.
EXTRA_HEIGHTS = 3
#: More vehicles than this leave in waves of at most this many (the search grows with the square of the
#: vehicles placed together: 50 in a field of homes 5 m apart take 8.5 s on this project's 2 cores, 100 took
#: ten minutes).
MAX_VEHICLES = 50
#: Metres every low way keeps from the other vehicles' low ways and homes (less where two homes are closer).
LOW_SEPARATION_M = 5.0
#: Metres a low way may first step aside from its straight line, to pass a neighbour's home at more than
#: LOW_SEPARATION_M (homes in a line, ways along it). Where the ground allows low ways, it does so within
#: this distance of the straight one (:func:`gcs.flight.spread.low_ways_allowed`).
SIDESTEP_M = 6.0


def _vehicle_legs(up: np.ndarray, start: np.ndarray, height_z_m: float, t0_s: float, limits: TransferLimits) -> list[Leg]:
    top = np.array([up[0], up[1], max(height_z_m, up[2])])
    climb = _leg(up, top, t0_s, limits.up)
    over = np.array([start[0], start[1], top[2]])
    cross = _leg(top, over, climb.end_s, limits.across)
    return [climb, cross, _leg(over, start, cross.end_s, vertical_profile(over[2], start[2], limits))]


def _low_vehicle_legs(up: np.ndarray, start: np.ndarray, t0_s: float, limits: TransferLimits,
                      side: int = 0) -> list[Leg]:
    """A low way to under ``start``, then the climb: straight (``side`` 0), or first SIDESTEP_M to the
    left (+1) or right (-1) of the straight way, off a line of homes it would otherwise run along."""
    under = np.array([start[0], start[1], up[2]])
    out: list[Leg] = []
    a, t = up, t0_s
    if side:
        way = (under - up)[:2]
        left = np.array([-way[1], way[0]]) / max(float(np.linalg.norm(way)), 1e-9)
        a = up + np.array([*(side * SIDESTEP_M * left), 0.0])
        out.append(_leg(up, a, t, limits.across, low=True))
        t = out[-1].end_s
    cross = _leg(a, under, t, limits.across, low=True)
    return [*out, cross, _leg(under, start, cross.end_s, vertical_profile(under[2], start[2], limits))]


def _low_ways(up: np.ndarray, start: np.ndarray, limits: TransferLimits) -> list[list[Leg]]:
    """A vehicle's low ways, timed from 0: straight, and with a sidestep to either side (a way shorter
    than two sidesteps has none)."""
    straight = _low_vehicle_legs(up, start, 0.0, limits)
    if np.linalg.norm((start - up)[:2]) < 2 * SIDESTEP_M:
        return [straight]
    return [straight] + [_low_vehicle_legs(up, start, 0.0, limits, side) for side in (1, -1)]


def _way_blocks(way: list[Leg], ups: np.ndarray, need: np.ndarray, k: int, j: int) -> bool:
    """Whether ``k``'s low ``way`` passes within the low distance of ``j``'s home."""
    return need[j, k] > 0 and any(segment_distance_2d(leg.a, leg.b, ups[j], ups[j]) < need[j, k]
                                  for leg in way if leg.low)


def low_need_m(ups_enu: np.ndarray) -> np.ndarray:
    """``(n, n)`` the distance two vehicles keep while either is low: LOW_SEPARATION_M, or their hover
    points' distance less 0.5 m where they stand closer (0 at one spot: they stand together already)."""
    d = np.linalg.norm(ups_enu[:, None, :] - ups_enu[None, :, :], axis=2)
    return np.clip(np.minimum(LOW_SEPARATION_M, d - 0.5), 0.0, None)


def low_order(ups_enu: np.ndarray, ways: list[list[list[Leg]]], need: np.ndarray, order: list[int]) -> tuple[list[int], set[int]]:
    """``order``, with each vehicle placed after those near whose homes all its low ``ways`` (per vehicle,
    :func:`_low_ways`) pass (they leave before it comes by); where some wait for each other, the first of
    them in ``order`` goes first (and is returned among the second item: those placed before a vehicle
    whose home they pass)."""
    n = len(order)
    after = [set.intersection(*({j for j in range(n) if j != k and _way_blocks(w, ups_enu, need, k, j)} for w in ways[k]))
             if ways[k] else set() for k in range(n)]
    out: list[int] = []
    first_of_cycles: set[int] = set()
    left = list(order)
    while left:
        k = next((k for k in left if not after[k] - set(out)), None)
        if k is None:
            k = left[0]
            first_of_cycles.add(k)
        out.append(k)
        left.remove(k)
    return out, first_of_cycles


def _samples(legs: list[Leg], n_steps: int) -> np.ndarray:
    """``(n_steps, 3)`` positions at ``k * STEP_S``."""
    return leg_states(legs, np.arange(n_steps) * STEP_S)[0]


def plan_spread_timed(ups_enu: np.ndarray, starts_enu: np.ndarray, floors_z_m: np.ndarray, safe_m: float,
                      limits: TransferLimits = TransferLimits(), low_allowed: np.ndarray | None = None,
                      under_floors_z_m: np.ndarray | None = None) -> list[list[Leg]] | None:
    """Each vehicle's legs (climb, cross, down) from ``ups_enu (n, 3)`` to ``starts_enu (n, 3)``, placed
    one by one: of its floor and ``EXTRA_HEIGHTS`` heights a safe
    distance apart above it, the one and the earliest start (a multiple of STEP_S) that end soonest with
    the vehicle never within ``safe_m`` (+ BETWEEN_SAMPLES_M) of a placed one while both are above their
    hover heights, and their low distances while either is low; a vehicle ``low_allowed (n,)`` (default
    none) tries its low way first, and one whose ``under_floors_z_m (n,)`` lie below its floor also the
    crossing there. None when some vehicle finds no start (one is blocked for good when it is blocked after
    every placed vehicle has come to rest). More than MAX_VEHICLES leave in waves (:func:`gcs.flight.spread_waves.in_waves`).
    The order: the one that must cross highest first, then the one whose start is farthest from the homes
    (it clears the way soonest and rests where it blocks no one's climb)."""
    n = len(ups_enu)
    allowed = np.zeros(n, bool) if low_allowed is None else np.asarray(low_allowed, bool)
    under = np.asarray(floors_z_m if under_floors_z_m is None else under_floors_z_m, float)
    if n > MAX_VEHICLES:
        from gcs.flight.spread_waves import in_waves

        return in_waves(np.asarray(ups_enu, float), np.asarray(starts_enu, float), np.asarray(floors_z_m, float),
                        under, safe_m, limits, allowed)
    return placed_timed(ups_enu, starts_enu, floors_z_m, under, safe_m, limits, allowed)


def placed_timed(ups_enu, starts_enu, floors_z_m, under, safe_m: float, limits: TransferLimits, allowed: np.ndarray,
            statics: Statics | None = None) -> list[list[Leg]] | None:
    """:func:`plan_spread_timed` of vehicles no more than MAX_VEHICLES, kept from ``statics`` too."""
    legs = _place(ups_enu, starts_enu, floors_z_m, under, safe_m, limits, allowed, True, statics)
    # a vehicle that went low past the home of one placed after it may leave that one no start: then again,
    # without letting it
    return legs if legs is not None or not allowed.any() else _place(ups_enu, starts_enu, floors_z_m, under, safe_m,
                                                                      limits, allowed, False, statics)


@dataclass(frozen=True)
class Statics:
    """Vehicles at rest through a wave: ``positions_enu_m (m, 3)``, whether each is above its hover height
    ``high (m,)``, and the low distance each wave vehicle keeps from each ``low_m (n_wave, m)``."""

    positions_enu_m: np.ndarray
    high: np.ndarray
    low_m: np.ndarray


def _place(ups_enu, starts_enu, floors_z_m, under_floors_z_m, safe_m: float, limits: TransferLimits,
           allowed: np.ndarray, past_homes: bool, statics: Statics | None = None) -> list[list[Leg]] | None:
    """:func:`plan_spread_timed`'s placement; ``past_homes``: the first of vehicles waiting for each other
    (:func:`low_order`) may go low past the homes of those placed after it (they must leave in time);
    ``statics``: vehicles at rest all the while (other waves), which no way may meet."""
    n = len(ups_enu)
    ups, starts = np.asarray(ups_enu, float), np.asarray(starts_enu, float)
    floors = np.asarray(floors_z_m, float)
    need = safe_m + BETWEEN_SAMPLES_M
    placed: list[int] = []
    legs: list[list[Leg] | None] = [None] * n
    far = np.linalg.norm(starts[:, :2] - ups[:, :2].mean(axis=0), axis=1)
    order = sorted(range(n), key=lambda k: (-floors[k], -far[k], k))  # the farthest first: it clears the way
    low_m = low_need_m(ups)
    ways = [_low_ways(ups[k], starts[k], limits) if allowed[k] else [] for k in range(n)]
    cycles: set[int] = set()
    if allowed.any():
        order, cycles = low_order(ups, ways, low_m, order)
    for k in order:
        placed_end = max((legs[j][-1].end_s for j in placed), default=0.0)
        longest = _vehicle_legs(ups[k], starts[k], floors[k] + EXTRA_HEIGHTS * safe_m, 0.0, limits)[-1].end_s
        horizon = int(np.ceil((2 * placed_end + longest) / STEP_S)) + 3
        others = None
        if placed:  # theirs at every step (H, m, 3), whether each has left its hover height (H, m), low distances (m,)
            positions = np.stack([_samples(legs[j], horizon) for j in placed], axis=1)
            others = (positions, positions[:, :, 2] > ups[placed][:, 2][None, :] + 0.5, low_m[k, placed])
        shapes = [_vehicle_legs(ups[k], starts[k], floors[k] + m * safe_m, 0.0, limits) for m in range(EXTRA_HEIGHTS + 1)]
        if under_floors_z_m[k] < floors[k] - 1.0:  # under the others' starts, then up to its own
            shapes.append(_vehicle_legs(ups[k], starts[k], float(under_floors_z_m[k]), 0.0, limits))
        unplaced = [j for j in range(n) if legs[j] is None and j != k]
        lows = [w for w in ways[k] if not any(_way_blocks(w, ups, low_m, k, j) for j in unplaced)]
        if past_homes and k in cycles and not lows:
            lows = ways[k][:1]
        shapes[:0] = lows  # tried first: ties go low
        best: list[Leg] | None = None
        for shape in shapes:
            dur = shape[-1].end_s
            if best is not None and dur >= best[-1].end_s:
                continue
            if statics is not None and _meets_statics(shape, ups[k], statics, statics.low_m[k], need):
                continue
            t0 = _earliest_start(k, shape, ups, placed, others, placed_end, need)
            if t0 is not None and (best is None or t0 + dur < best[-1].end_s):
                best = [replace(leg, t0_s=leg.t0_s + t0) for leg in shape]
        if best is None:
            return None
        legs[k] = best
        placed.append(k)
    return legs


def _meets_statics(shape: list[Leg], up: np.ndarray, statics: Statics, low_m: np.ndarray, need_m: float) -> bool:
    """Whether ``shape`` (from hover point ``up``) comes within ``need_m`` of a vehicle at rest while both are
    above their hover heights, or within its low distance ``low_m (m,)`` while either is not, at any start
    (they do not move: when it leaves does not matter)."""
    own = _samples(shape, int(np.ceil(shape[-1].end_s / STEP_S)) + 1)
    rel = statics.positions_enu_m[None, :, :] - own[:, None, :]  # (S, m, 3)
    both_high = (own[:, 2] > up[2] + 0.5)[:, None] & statics.high[None, :]
    if np.any(both_high & (np.linalg.norm(rel, axis=2) < need_m)):
        return True
    low = ~(both_high[:-1] & both_high[1:])
    return bool(np.any(low & (closest_in_steps(rel) < low_m[None, :])))


def _earliest_start(k: int, shape: list[Leg], ups: np.ndarray, placed: list[int],
                    others: tuple[np.ndarray, np.ndarray, np.ndarray] | None, placed_end: float,
                    need_m: float) -> float | None:
    """The first start (a multiple of STEP_S) at which vehicle ``k`` flying ``shape`` (timed from 0) keeps
    ``need_m`` from every placed vehicle while both are above their hover heights, and their low distances
    while either is not, within each step (``others``: their positions ``(H, m, 3)`` at every step, whether
    each has left its hover height ``(H, m)``, their low distances from ``k`` ``(m,)``), or None: past
    ``placed_end`` the others are at rest, and a start that meets them then meets them at any later start,
    as does any start after a moment at which waiting at its hover point meets one."""
    if not placed:
        return 0.0
    positions, high_others, low_m = others
    own = _samples(shape, int(np.ceil(shape[-1].end_s / STEP_S)) + 1)  # (S, 3)
    horizon = len(positions)
    high_own = own[:, 2] > ups[k][2] + 0.5
    checks_low = bool(np.any(low_m > 0))
    # waiting at its hover point (low) until step j0: clear when no step before j0 meets a placed one
    rest_rel = positions - own[:1][:, None, :]
    rest_hits = np.any(closest_in_steps(rest_rel) < low_m[None, :], axis=1) if checks_low else np.zeros(horizon - 1, bool)
    rest_clear_to = int(np.argmax(rest_hits)) if rest_hits.any() else horizon  # the steps before it are clear
    j0 = first_clear_step(own, high_own, positions, high_others, low_m, need_m, rest_clear_to,
                          int(np.ceil(placed_end / STEP_S)))
    return None if j0 is None else j0 * STEP_S
