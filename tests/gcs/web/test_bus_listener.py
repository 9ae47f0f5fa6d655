"""The web server's requests over a real mosquitto, answered by a stand-in service (an aiomqtt client)."""

import asyncio
import json
import random
import signal

from paho.mqtt.packettypes import PacketTypes
from paho.mqtt.properties import Properties

from gcs.service.config import BrokerConfig
from gcs.web.bus_listener import BusListener
from gcs.web.fleet_view import FleetView
from tests.gcs.service.test_serve import _client, _until


async def _service(port: int, statuses: list[str], ready: asyncio.Event) -> None:
    """Answer the first abort request on fleet "air" with ``statuses`` in turn (as the service answers one; the
    web server's status probes go unanswered)."""
    async with _client(port, "stand-in-service") as c:
        await c.subscribe("fm2gcs/air/requests", qos=1)
        ready.set()
        m = await _until(c, lambda m: json.loads(m.payload).get("action") == "abort", 20)
        req = json.loads(m.payload)
        for status in statuses:
            props = Properties(PacketTypes.PUBLISH)
            props.CorrelationData = m.properties.CorrelationData
            await c.publish(m.properties.ResponseTopic, json.dumps({"id": req["id"], "status": status,
                                                                    "detail": f"abort flight f1: {status}"}),
                            qos=1, properties=props)


async def _ask_once(port: int, statuses: list[str], timeout_s: float) -> dict:
    listener = BusListener(BrokerConfig(port=port), FleetView(["air"]))
    ready = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        run = tg.create_task(listener.run())
        service = tg.create_task(_service(port, statuses, ready))
        await asyncio.wait_for(ready.wait(), 20)
        while listener.client is None:
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.5)  # its subscriptions are in
        answer = await listener.request("air", {"action": "abort", "flight": "f1"}, timeout_s)
        run.cancel()
        await service
    return answer


async def test_an_answer_that_is_only_accepted_in_time_is_shown_as_taken_not_as_silence(broker):
    """An abort's result comes once every vehicle is down (minutes from height): within the page's wait only
    "accepted" may come, which is shown as such, not as "no answer"."""
    answer = await _ask_once(broker.port, ["accepted"], 1.0)
    assert answer["status"] == "accepted" and "result not in yet after 1 s" in answer["detail"], answer
    answer = await _ask_once(broker.port, ["accepted", "result"], 5.0)
    assert answer["status"] == "result", answer


async def test_the_view_says_bus_offline_while_the_broker_is_gone_and_catches_up_when_it_is_back(broker):
    """The web server outlives its broker: offline while it is gone, then connected again, subscribed again, and
    the retained state published meanwhile is on the page."""
    view = FleetView(["air"])
    listener = BusListener(BrokerConfig(port=broker.port), view)

    async def until(predicate, what: str, timeout_s: float = 20.0) -> None:
        async with asyncio.timeout(timeout_s):
            while not predicate():
                await asyncio.sleep(0.05)

    async with asyncio.timeout(120), asyncio.TaskGroup() as tg:  # bounded: one CI run hung here for 14 min
        run = tg.create_task(listener.run())
        await until(lambda: view.bus_online, "online")
        broker.stop()
        await until(lambda: not view.bus_online, "offline")
        broker.start()
        async with _client(broker.port, "service") as c:  # what the service says while the page reconnects
            await c.publish("fm2gcs/air/service/status", json.dumps({"status": "online"}), qos=1, retain=True)
        await until(lambda: view.bus_online and view.fleets["air"].service_online is True, "back, caught up", 30.0)
        run.cancel()


async def test_a_cancel_ends_the_listener_even_when_the_broker_has_frozen(broker):
    """Cancelled while its broker is frozen (connections open, nothing answered), the listener ends, bounded:
    aiomqtt's disconnect then fails 5 s later with an MqttError in the cancel's place, which the reconnect loop
    took for an outage and went on for ever (the web server hung on its Ctrl-C)."""
    view = FleetView(["air"])
    listener = BusListener(BrokerConfig(port=broker.port), view)
    run = asyncio.create_task(listener.run())
    try:
        async with asyncio.timeout(20):
            while not view.bus_online:
                await asyncio.sleep(0.05)
        broker.proc.send_signal(signal.SIGSTOP)
        run.cancel()
        done, _ = await asyncio.wait([run], timeout=15)
        assert run in done and run.cancelled(), "the listener went on after its cancel"
    finally:
        broker.proc.send_signal(signal.SIGCONT)
        run.cancel()
        await asyncio.wait([run], timeout=15)


async def test_a_cancel_at_any_moment_of_connecting_subscribing_or_probing_ends_the_listener(broker):
    """Cancelled at a random moment of its connect, subscribes and first status probes, 100 times: it ends every
    time. aiomqtt waits with ``asyncio.wait_for``, which on Python 3.11 loses a cancel that lands as its call
    completes; unguarded, about one in fifteen of these listeners went on for ever (in its reading loop, or its
    probe's next request), which hung a CI run and would hang the web server's Ctrl-C."""
    rng = random.Random(25)
    for attempt in range(100):
        listener = BusListener(BrokerConfig(port=broker.port), FleetView(["air", "sea", "land"]))
        run = asyncio.create_task(listener.run())
        await asyncio.sleep(rng.uniform(0.0, 0.03))
        run.cancel()
        done, _ = await asyncio.wait([run], timeout=5)
        if not done:
            run.cancel()
            await asyncio.wait([run], timeout=10)
        assert run in done and run.cancelled(), f"attempt {attempt}: the listener went on after its cancel"
