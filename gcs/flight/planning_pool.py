"""Worker processes for planning next to a flight: spawned, their imports done before the first job, and
at a lower CPU priority than the process that streams setpoints, so that a plan on a busy machine takes
longer instead of the stream falling silent (PX4's COM_OF_LOSS_T is 1 s; less wall time on a fast SITL)."""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor

#: How much lower the planners' priority is (os.nice increment; 19 is the lowest): below the stream, above
#: a simulator beside it (sim.server.SIM_NICE), which would otherwise starve a replan in flight (measured: a
#: 0.4 s replan took 25 s at nice 10 beside two lockstep simulators on 2 cores).
NICE = 5


def _lower_priority(parent_pid: int) -> None:
    """A worker's set-up: the lower priority, and its end with the process that started it (a service killed
    outright left its planning worker behind, idle for good: seen after the suite's killed-service test)."""
    from planner.cycle_workers import end_with_parent

    end_with_parent(parent_pid)
    try:
        os.nice(NICE)
    except OSError:  # not allowed here: plan at the same priority
        pass


def _warm() -> None:
    import planner.replan  # noqa: F401  (numpy, scipy, scikit-fmm loaded before the first job)


def planning_pool(processes: int = 1) -> ProcessPoolExecutor:
    """A pool of ``processes`` planning workers (see the module), warming up in the background."""
    pool = ProcessPoolExecutor(processes, mp_context=mp.get_context("spawn"), initializer=_lower_priority,
                               initargs=(os.getpid(),))
    for _ in range(processes):
        pool.submit(_warm)
    return pool


def plan_processes() -> int:
    """How many processes a plan made on the ground splits its cycles over (``plan_formation``'s ``workers``):
    every core this process may run on. (A replan in flight keeps to one: the stream needs the rest.)"""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity call on this system
        return max(1, os.cpu_count() or 1)
