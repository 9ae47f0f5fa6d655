"""Waits that keep a cancel.

Python 3.11's ``asyncio.wait_for`` loses a cancel that lands as its awaitable completes (CPython gh-86296,
fixed in 3.12). In CI a stopped ``fm2gcs serve`` never exited twice in one run: its MQTT sender, cancelled
as a publish inside aiomqtt (``wait_for`` on the broker's acknowledgement) completed, went back to waiting
for work, and the service's task group waited for it for ever (the task dump of SIGUSR1 showed it). The
race is made here deterministically: the awaited future is resolved and the waiting task cancelled in one
callback, as the broker's PUBACK and SIGTERM met there.
"""

import asyncio
import sys

import pytest

from gcs.protocol.tasks import cancels_asked, kept_cancel, raise_if_cancelled_since, within
from gcs.service.bus import Bus, Outgoing
from gcs.service.config import ServiceConfig


def _resolve_and_cancel(fut: asyncio.Future, task: asyncio.Task) -> None:
    asyncio.get_running_loop().call_soon(lambda: (fut.set_result(None), task.cancel()))


async def _went_on_after_the_cancel(wait) -> bool:
    """Run ``wait(fut)`` in a task, resolve ``fut`` and cancel the task at once: did the task go on?"""
    fut = asyncio.get_running_loop().create_future()
    went_on = asyncio.Event()

    async def body():
        await wait(fut)
        went_on.set()
        await asyncio.sleep(3600)  # a loop waiting for more work

    task = asyncio.create_task(body())
    await asyncio.sleep(0)
    _resolve_and_cancel(fut, task)
    await asyncio.wait([task], timeout=1.0)
    task.cancel()  # the test's own cleanup, whatever happened
    await asyncio.wait([task], timeout=1.0)
    return went_on.is_set()


@pytest.mark.skipif(sys.version_info >= (3, 12), reason="3.12 rebuilt wait_for on asyncio.timeout")
async def test_python_3_11_wait_for_loses_a_cancel_that_meets_the_result():
    assert await _went_on_after_the_cancel(lambda fut: asyncio.wait_for(fut, 5.0))


async def test_within_keeps_it():
    assert not await _went_on_after_the_cancel(lambda fut: within(fut, 5.0))


async def test_kept_cancel_keeps_what_a_library_wait_for_lost():
    assert not await _went_on_after_the_cancel(lambda fut: kept_cancel(asyncio.wait_for(fut, 5.0), cancels_asked()))


@pytest.mark.skipif(sys.version_info >= (3, 12), reason="3.12's TaskGroup uncancels its parent")
async def test_python_3_11_task_group_leaves_a_cancel_counted_and_a_baseline_ignores_it():
    """A child failing while the parent waits for the others: the parent was asked to cancel (to stop
    waiting) and is never uncancelled. The service's connection task met it after every broker outage."""
    async def fail():
        await asyncio.sleep(0.01)
        raise OSError("broker gone")

    async def connection():
        with pytest.raises(ExceptionGroup):
            async with asyncio.TaskGroup() as tg:
                tg.create_task(fail())
                tg.create_task(asyncio.sleep(3600))
        left = cancels_asked()
        raise_if_cancelled_since(left)  # nothing asked since: goes on
        return left

    assert await asyncio.create_task(connection()) == 1


class _AckingPublisher:
    """Publishes as aiomqtt 2.5 does (``asyncio.wait_for`` on the broker's acknowledgement), the broker's
    acknowledgement arriving together with a cancel of the publishing task on its first publish."""

    def __init__(self) -> None:
        self.published: list[str] = []

    async def publish(self, topic, payload, qos=0, retain=False, properties=None):
        fut = asyncio.get_running_loop().create_future()
        if not self.published:
            _resolve_and_cancel(fut, asyncio.current_task())
        else:
            fut.set_result(None)
        await asyncio.wait_for(fut, 5.0)
        self.published.append(topic)


async def test_the_bus_sender_ends_when_its_cancel_met_a_publish():
    bus = Bus(ServiceConfig(fleet="t"), on_message=None)
    client = _AckingPublisher()
    bus.send(Outgoing("fm2gcs/t/a", b"1"))
    bus.send(Outgoing("fm2gcs/t/b", b"2"))
    sender = asyncio.create_task(bus._sender(client))
    done, _ = await asyncio.wait([sender], timeout=2.0)
    if not done:
        sender.cancel()
    assert done and sender.cancelled(), "the sender went back to waiting for work after its cancel"
    assert client.published[0] == "fm2gcs/t/a"  # the acknowledged one is not sent again


class _FrozenAfterOnline(_AckingPublisher):
    """A broker that takes the subscriptions, then acknowledges the service's online as SIGTERM arrives (seen
    in CI when the subscriptions still came after the online: the subscribe that followed timed out, 'Operation
    timed out' 5 s later, and no offline was said)."""

    def __init__(self) -> None:
        super().__init__()
        self.subscribed: list[str] = []

    async def subscribe(self, topic, qos=0):
        await asyncio.sleep(0.01)
        self.subscribed.append(topic)


async def test_a_session_whose_stop_met_the_online_acknowledgement_still_says_offline():
    bus = Bus(ServiceConfig(fleet="t"), on_message=None)
    client = _FrozenAfterOnline()

    async def connection():
        await bus._session(client, cancels_asked())

    session = asyncio.create_task(connection())
    done, _ = await asyncio.wait([session], timeout=5.0)
    assert done and session.cancelled(), "the session did not end as cancelled"
    assert client.published == [bus.topics.service_status, bus.topics.service_status]  # online, then offline
    assert client.subscribed == bus.subscriptions  # before the online: a request sent on seeing it is heard


async def test_cancel_and_wait_keeps_the_callers_own_cancel():
    """The tasks' cancels are swallowed, the caller's is not (a stop asked while it waits must propagate)."""
    import asyncio

    from gcs.protocol.tasks import cancel_and_wait

    async def slow_to_end():
        try:
            await asyncio.sleep(10)
        except asyncio.CancelledError:
            await asyncio.sleep(0.5)  # its own clean-up takes a while
            raise

    child = asyncio.create_task(slow_to_end())
    await asyncio.sleep(0)
    await cancel_and_wait(child)  # its cancel: swallowed
    assert child.cancelled()
    child = asyncio.create_task(slow_to_end())
    await asyncio.sleep(0)
    waiter = asyncio.create_task(cancel_and_wait(child))
    await asyncio.sleep(0.1)
    waiter.cancel()  # the caller is stopped while it waits
    with pytest.raises(asyncio.CancelledError):
        await waiter
    assert waiter.cancelled()
