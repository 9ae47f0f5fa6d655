"""The cyclic garbage collector kept off what a setpoint stream holds while it streams.

A full collection walks every object alive: with a hundred vehicles' plan in memory it held the event loop
132 ms (measured 2026-12-22 with ``gc.callbacks`` in ``bench swarm``'s stream to 100 vehicles, three plans
held: its worst pause; 0.9 ms with them frozen), so every vehicle's setpoints stopped for that long. While
any stream runs, the objects alive when it began (the plan, its trajectories, the maps) are frozen out of
the collector's sight (``gc.freeze``); when the last stream ends they are handed back (``gc.unfreeze``),
so a service flying one flight after another frees each one's garbage as before.
"""

from __future__ import annotations

import gc

_streams = 0  # streams running in this process


def stream_started() -> None:
    """A stream begins: the objects alive now are frozen (the first stream of several does it)."""
    global _streams
    _streams += 1
    if _streams == 1:
        gc.freeze()


def stream_ended() -> None:
    """A stream ends: with the last one, the frozen objects are the collector's again."""
    global _streams
    _streams = max(0, _streams - 1)
    if _streams == 0:
        gc.unfreeze()
