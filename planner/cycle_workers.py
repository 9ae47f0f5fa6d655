"""A cycle's advances split over processes (pure computation, no I/O of its own).

Within a cycle every vehicle advances from the positions the cycle started with (the paper's loop: each
``W_i`` holds where the others *are*), so the vehicles' partial paths are independent and may be computed
side by side. Worker processes are forked once a plan's loop has built its maps (they share them, copy on
write); each cycle they get the cycle's positions and goals and the vehicles' last advances, and return
their vehicles' new positions. The plan is the same, to the bit, as with one process: each vehicle's
advance is computed from the same inputs by the same code. A vehicle's refusal (walled in too long) comes
back as its error, raised for the first such vehicle in the vehicles' order, as the one-process loop does.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import dataclass

import numpy as np

#: Below this many vehicles a cycle is a few milliseconds: the processes' hand-over would cost more.
MIN_VEHICLES = 16
#: Chunks a cycle's vehicles are cut into per worker (the costs of vehicles differ: a widened window is a
#: larger march; smaller chunks even the workers' loads out).
CHUNKS_PER_WORKER = 4

_LOOP = None  # the plan's loop, in a forked worker (set in the parent just before the fork)


@dataclass(frozen=True)
class _Chunk:
    """One worker's share of a cycle: vehicles ``idx`` from ``positions (n, 3)`` to ``goals (n, 3)``."""

    cycle: int
    idx: np.ndarray
    cells: np.ndarray
    positions: np.ndarray
    goals: np.ndarray
    last_step: np.ndarray
    blocked_since: dict


def end_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """In a worker process started by ``parent_pid`` (its pid, taken there: a parent killed while the worker
    was still importing is gone before this runs): a daemon thread that ends the process once that parent has
    gone. A parent killed outright (SIGKILL) leaves its pool's workers behind otherwise: each holds the write
    end of its own task pipe (fork copies it, and a spawned executor's worker keeps both), so no end of file
    ever reaches it."""
    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()


def _worker_setup(parent_pid: int) -> None:
    """A worker leaves Ctrl-C to the plan's process, which ends the workers (no traceback of theirs), and
    ends with that process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    end_with_parent(parent_pid)


def _advance_chunk(chunk: _Chunk):
    """In a worker: the chunk's vehicles' new positions, last advances and held-since cycles (or an error)."""
    loop = _LOOP
    loop.last_step = chunk.last_step.copy()
    loop.blocked_since = dict(chunk.blocked_since)
    out = []
    for i in chunk.idx:
        try:
            new = loop.advance(chunk.cycle, int(i), chunk.cells, chunk.positions[i], chunk.goals[i])
        except Exception as e:  # the caller raises it in the vehicles' order
            out.append((int(i), None, 0.0, None, e))
        else:
            out.append((int(i), new, float(loop.last_step[i]), loop.blocked_since.get(int(i)), None))
    return out


class CycleWorkers:
    """``processes`` forked workers advancing a plan loop's vehicles (see the module); a context manager:
    the workers end with it, whatever ends the plan. ``loop``: the plan's loop, with ``advance(c, i, cells,
    here, goal)``, ``last_step`` and ``blocked_since`` (:class:`planner.formation._CycleLoop`)."""

    def __init__(self, loop, processes: int) -> None:
        global _LOOP
        self.loop = loop
        self.processes = processes
        _LOOP = loop
        try:
            self.pool = mp.get_context("fork").Pool(processes, initializer=_worker_setup,
                                                      initargs=(os.getpid(),))
        finally:
            _LOOP = None

    def __enter__(self) -> "CycleWorkers":
        return self

    def __exit__(self, *exc) -> None:
        self.pool.terminate()
        self.pool.join()

    def advance_all(self, c: int, cells: np.ndarray, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Every vehicle's advance of cycle ``c`` (``(n, 3)``), the loop's ``last_step`` and ``blocked_since``
        updated as the one-process loop updates them."""
        loop, n = self.loop, len(positions)
        k = max(1, self.processes * CHUNKS_PER_WORKER)
        chunks = [_Chunk(c, idx, cells, positions, goals, loop.last_step, dict(loop.blocked_since))
                  for idx in np.array_split(np.arange(n), min(k, n)) if len(idx)]
        new = np.zeros((n, 3))
        errors = []
        for part in self.pool.imap_unordered(_advance_chunk, chunks):
            for i, p, step, since, error in part:
                if error is not None:
                    errors.append((i, error))
                    continue
                new[i] = p
                loop.last_step[i] = step
                if since is None:
                    loop.blocked_since.pop(i, None)
                else:
                    loop.blocked_since[i] = since
        if errors:
            raise min(errors, key=lambda e: e[0])[1]
        return new
