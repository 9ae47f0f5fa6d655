"""Helpers for asyncio tasks that leave nothing behind."""

from __future__ import annotations

import asyncio


async def cancel_and_wait(*tasks: asyncio.Task | None) -> None:
    """Cancel the tasks and wait until each has finished (None entries are skipped)."""
    live = [t for t in tasks if t is not None]
    for t in live:
        t.cancel()
    for t in live:
        try:
            await t
        except asyncio.CancelledError:
            pass


async def within(aw, timeout_s: float | None):
    """``await aw``, for ``timeout_s`` at most (then TimeoutError; None: no bound), in the current task.

    Our replacement for ``asyncio.wait_for``: on Python 3.11 that loses a cancel which lands as its awaitable
    completes (CPython gh-86296; 3.12 rebuilt it on ``asyncio.timeout``), after which a loop goes on and
    can wait forever. ``asyncio.timeout`` does not lose it."""
    async with asyncio.timeout(timeout_s):
        return await aw


def cancels_asked() -> int:
    """How many times the current task has been asked to cancel (``Task.cancelling``): the baseline of
    :func:`raise_if_cancelled_since`."""
    task = asyncio.current_task()
    return task.cancelling() if task is not None else 0


def raise_if_cancelled_since(base: int) -> None:
    """Raise CancelledError when the current task was asked to cancel since ``base`` (:func:`cancels_asked`)
    but goes on: a library's own ``asyncio.wait_for`` (aiomqtt's publish, subscribe and connect) may have lost
    the cancel (see :func:`within`); call it in a loop after each such await. A baseline, not zero: Python
    3.11's TaskGroup leaves a cancel counted on its parent task when a child fails while the parent waits for
    the others (seen: a service's connection task after a broker outage)."""
    if cancels_asked() > base:
        raise asyncio.CancelledError
