"""A spread-out of more vehicles than the timed search places together (:data:`MAX_VEHICLES`): in waves.

Each wave is placed by the timed search (:func:`gcs.flight.spread_timed.placed_timed`) among its own
vehicles, kept from the vehicles at rest meanwhile (those of the waves before at their starts, those of the
waves after hovering over their homes). A wave then leaves as early as its ways, flown on its own clock,
keep every vehicle of the waves before it (flying or at rest) at the safe distance while both are above
their hover heights and at their low distance while either is low, checked at every step of the search
(:func:`gcs.flight.spread_clearance.wave_clear`); it may always leave once they are at rest, which is
what its placement assumed.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gcs.flight.spread import Leg, leg_states
from gcs.flight.spread_clearance import wave_clear
from gcs.flight.spread_timed import BETWEEN_SAMPLES_M, MAX_VEHICLES, STEP_S, Statics, low_need_m, placed_timed
from gcs.flight.transfer import TransferLimits

#: Steps of the search between the starts tried for a wave (5 s).
SHIFT_STEPS = 10


def in_waves(ups, starts, floors, under, safe_m: float, limits: TransferLimits, allowed: np.ndarray
             ) -> list[list[Leg]] | None:
    """Legs for every vehicle of ``ups (n, 3)`` to ``starts (n, 3)`` (as
    :func:`gcs.flight.spread_timed.plan_spread_timed`), in waves of at most MAX_VEHICLES of even sizes, the
    vehicles whose starts lie farthest from the homes first (the later ones do not cross their starts), each
    leaving as early as it keeps clear of the waves before. None when a wave finds no plan."""
    n = len(ups)
    far = np.linalg.norm(starts[:, :2] - ups[:, :2].mean(axis=0), axis=1)
    order = sorted(range(n), key=lambda k: (-far[k], k))
    n_waves = -(-n // MAX_VEHICLES)
    size = -(-n // n_waves)
    waves = [order[i:i + size] for i in range(0, n, size)]
    low_all = low_need_m(ups)
    legs: list[list[Leg] | None] = [None] * n
    for w, wave in enumerate(waves):
        before = [k for v in waves[:w] for k in v]
        after = [k for v in waves[w + 1:] for k in v]
        statics = Statics(np.concatenate([starts[before], ups[after]]).reshape(-1, 3),
                          np.array([True] * len(before) + [False] * len(after), dtype=bool),
                          low_all[np.ix_(wave, before + after)])
        own = placed_timed(ups[wave], starts[wave], floors[wave], under[wave], safe_m, limits, allowed[wave], statics)
        if own is None:
            return None
        shift = 0.0
        if before:
            shift = earliest_shift_s([legs[k] for k in before], own, ups[before], ups[wave],
                                     low_all[np.ix_(wave, before)], safe_m + BETWEEN_SAMPLES_M)
        for k, mine in zip(wave, own):
            legs[k] = [replace(leg, t0_s=leg.t0_s + shift) for leg in mine]
    return legs


def earliest_shift_s(before: list[list[Leg]], wave: list[list[Leg]], ups_before: np.ndarray, ups_wave: np.ndarray,
                     low_m: np.ndarray, need_m: float) -> float:
    """The earliest delay (a multiple of SHIFT_STEPS steps) of ``wave``'s legs at which none of its vehicles
    comes within ``need_m`` of one flying ``before`` while both are above their hover heights (``ups_*``), or
    within their low distance ``low_m (n_wave, n_before)`` while either is not; at most the moment the last
    of ``before`` comes to rest (then they are at rest where the wave's placement kept away from)."""
    rest_s = max(l[-1].end_s for l in before)
    last = int(np.ceil(rest_s / STEP_S))
    wave_end_s = max(l[-1].end_s for l in wave)
    shifts = list(range(0, last, SHIFT_STEPS))
    # the steps each shift checks: up to the later of their rest and the wave's end
    n_steps = [int(np.ceil(max(rest_s, j * STEP_S + wave_end_s) / STEP_S)) + 2 for j in shifts]
    # theirs do not move with the shift: sampled once, up to the latest end any shift reaches
    t_all = np.arange(int(np.ceil(max(rest_s, last * STEP_S + wave_end_s) / STEP_S)) + 2) * STEP_S
    theirs = np.stack([leg_states(l, t_all)[0] for l in before], axis=1)  # (S, m, 3)
    theirs_high = theirs[:, :, 2] > ups_before[None, :, 2] + 0.5
    # the wave's at each step s from the latest shift before its start (s < 0: at rest) to its last end
    first = shifts[-1] if shifts else 0
    steps = np.arange(-first, max((n - j for n, j in zip(n_steps, shifts)), default=0)) * STEP_S
    mine = np.stack([leg_states(l, steps)[0] for l in wave], axis=1)  # (S', k, 3)
    mine_high = mine[:, :, 2] > ups_wave[None, :, 2] + 0.5
    for j, n in zip(shifts, n_steps):
        if wave_clear(theirs, theirs_high, mine, mine_high, first - j, n, low_m, need_m):
            return j * STEP_S
    return last * STEP_S
