"""Helpers for asyncio tasks that leave nothing behind."""

from __future__ import annotations

import asyncio


async def cancel_and_collect(*tasks: asyncio.Task | None) -> list[tuple[asyncio.Task, BaseException]]:
    """Cancel the tasks and wait until each has finished (None entries are skipped); returns each task that
    ended with an error of its own, with it. A cancel of the caller while it waits is the caller's and
    propagates (the tasks' cancels are theirs, and are not): ``asyncio.wait`` raises only for the former."""
    live = [t for t in tasks if t is not None]
    for t in live:
        t.cancel()
    if live:
        await asyncio.wait(live)
    return [(t, t.exception()) for t in live if not t.cancelled() and t.exception() is not None]


async def cancel_and_wait(*tasks: asyncio.Task | None) -> None:
    """:func:`cancel_and_collect`, with the first task's own error raised here."""
    failed = await cancel_and_collect(*tasks)
    if failed:
        raise failed[0][1]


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


async def kept_cancel(aw, base: int):
    """``await aw`` (a library's call that waits with ``asyncio.wait_for``) and keep a cancel it lost: raised
    once it returns, and in place of the error it then fails with (seen: a SIGTERM landing with the PUBACK of
    the service's online, then the next subscribe timing out 5 s later against a frozen broker; the error
    was the lost cancel's). ``base``: :func:`cancels_asked` before the caller's calls."""
    try:
        result = await aw
    except Exception:
        raise_if_cancelled_since(base)
        raise
    raise_if_cancelled_since(base)
    return result
