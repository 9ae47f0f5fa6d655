"""A spread-out kept apart by time as well as height: each vehicle climbs over its home to a crossing
height, crosses, and goes down to its start, leaving as early as it may without coming within the safe
distance of any vehicle already placed (searched on a 0.5 s grid, checked at every sample with a margin
for what happens between samples). Vehicles that need the same height fly at it, one after another as
the ones before clear the way, instead of being stacked a safe distance above each other (a stack of 30
reaches a kilometre).

Only for a flight that streams the legs on one clock (offboard): a mission flight moves phase by phase
and keeps the stacked plan of :func:`gcs.flight.spread.plan_spread`, whose safety needs no timing.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gcs.flight.spread import Leg, _leg, leg_states, vertical_profile
from gcs.flight.transfer import TransferLimits

STEP_S = 0.5
#: Metres added to the safe distance at the samples: two vehicles closing at the transfer's top speeds
#: (2 x 5.6 m/s) come 2.8 m closer in half a step.
BETWEEN_SAMPLES_M = 2.8
#: Crossing heights tried for each vehicle: its floor and this many safe distances above it.
EXTRA_HEIGHTS = 3
#: More vehicles than this are stacked (the search grows with the square of their number).
MAX_VEHICLES = 12


def _vehicle_legs(up: np.ndarray, start: np.ndarray, height_z_m: float, t0_s: float, limits: TransferLimits) -> list[Leg]:
    top = np.array([up[0], up[1], max(height_z_m, up[2])])
    climb = _leg(up, top, t0_s, limits.up)
    over = np.array([start[0], start[1], top[2]])
    cross = _leg(top, over, climb.end_s, limits.across)
    return [climb, cross, _leg(over, start, cross.end_s, vertical_profile(over[2], start[2], limits))]


def _samples(legs: list[Leg], n_steps: int) -> np.ndarray:
    """``(n_steps, 3)`` positions at ``k * STEP_S``."""
    return leg_states(legs, np.arange(n_steps) * STEP_S)[0]


def plan_spread_timed(ups_enu: np.ndarray, starts_enu: np.ndarray, floors_z_m: np.ndarray, safe_m: float,
                      limits: TransferLimits = TransferLimits()) -> list[list[Leg]] | None:
    """Each vehicle's legs (climb, cross, down) from ``ups_enu (n, 3)`` to ``starts_enu (n, 3)``, placed
    one by one: of its floor and ``EXTRA_HEIGHTS`` heights a safe
    distance apart above it, the one and the earliest start (a multiple of STEP_S) that end soonest with
    the vehicle never within ``safe_m`` (+ BETWEEN_SAMPLES_M) of a placed one while both are above their
    hover heights. None when some vehicle finds no start (one is blocked for good when it is blocked after
    every placed vehicle has come to rest), or for more than MAX_VEHICLES.
    The order: the one that must cross highest first, then the one whose start is farthest from the homes
    (it clears the way soonest and rests where it blocks no one's climb)."""
    n = len(ups_enu)
    if n > MAX_VEHICLES:
        return None
    ups, starts = np.asarray(ups_enu, float), np.asarray(starts_enu, float)
    floors = np.asarray(floors_z_m, float)
    need = safe_m + BETWEEN_SAMPLES_M
    placed: list[int] = []
    legs: list[list[Leg] | None] = [None] * n
    far = np.linalg.norm(starts[:, :2] - ups[:, :2].mean(axis=0), axis=1)
    for k in sorted(range(n), key=lambda k: (-floors[k], -far[k], k)):  # the farthest first: it clears the way
        placed_end = max((legs[j][-1].end_s for j in placed), default=0.0)
        longest = _vehicle_legs(ups[k], starts[k], floors[k] + EXTRA_HEIGHTS * safe_m, 0.0, limits)[-1].end_s
        horizon = int(np.ceil((2 * placed_end + longest) / STEP_S)) + 3
        others = None
        if placed:  # theirs at every step (H, m, 3), and whether each has left its hover height (H, m)
            positions = np.stack([_samples(legs[j], horizon) for j in placed], axis=1)
            others = (positions, positions[:, :, 2] > ups[placed][:, 2][None, :] + 0.5)
        best: list[Leg] | None = None
        for m in range(EXTRA_HEIGHTS + 1):
            shape = _vehicle_legs(ups[k], starts[k], floors[k] + m * safe_m, 0.0, limits)
            dur = shape[-1].end_s
            if best is not None and dur >= best[-1].end_s:
                continue
            t0 = _earliest_start(k, shape, ups, placed, others, placed_end, need)
            if t0 is not None and (best is None or t0 + dur < best[-1].end_s):
                best = [replace(leg, t0_s=leg.t0_s + t0) for leg in shape]
        if best is None:
            return None
        legs[k] = best
        placed.append(k)
    return legs


def _earliest_start(k: int, shape: list[Leg], ups: np.ndarray, placed: list[int],
                    others: tuple[np.ndarray, np.ndarray] | None, placed_end: float, need_m: float) -> float | None:
    """The first start (a multiple of STEP_S) at which vehicle ``k`` flying ``shape`` (timed from 0) keeps
    ``need_m`` from every placed vehicle (``others``: their positions ``(H, m, 3)`` at every step and whether
    each has left its hover height ``(H, m)``), or None: past ``placed_end`` the others are at rest, and a
    start that meets them then meets them at any later start."""
    if not placed:
        return 0.0
    positions, high_others = others
    own = _samples(shape, int(np.ceil(shape[-1].end_s / STEP_S)) + 1)  # (S, 3)
    horizon = len(positions)
    high_own = own[:, 2] > ups[k][2] + 0.5
    first_high = int(np.argmax(high_own)) if high_own.any() else len(own)
    for j0 in range(0, int(np.ceil(placed_end / STEP_S)) + 2):
        # positions from the moment it leaves its hover height to the end of everyone's transfer
        lo = j0 + first_high
        hi = max(j0 + len(own), int(np.ceil(placed_end / STEP_S)) + 1)
        if hi > horizon:
            return None
        mine = np.concatenate([own[first_high:], np.repeat(own[-1:], max(0, hi - j0 - len(own)), axis=0)])[: hi - lo]
        d = np.linalg.norm(positions[lo:hi] - mine[:, None, :], axis=2)
        if not np.any(high_others[lo:hi] & (d < need_m)):
            return j0 * STEP_S
    return None
