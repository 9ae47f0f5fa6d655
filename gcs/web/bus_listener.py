"""The web server's own MQTT client: it subscribes to what the page shows, feeds :class:`FleetView`, rides
out broker outages (the page says "bus offline" and catches up on the retained messages when it is back),
and sends the page's commands as the service's own requests, waiting for their answers."""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import time

import aiomqtt
from paho.mqtt.packettypes import PacketTypes
from paho.mqtt.properties import Properties

from gcs.protocol.tasks import cancels_asked, kept_cancel, raise_if_cancelled_since, within
from gcs.service.bus import NO_DELAY
from gcs.service.config import BrokerConfig
from gcs.web.fleet_view import FleetView

logger = logging.getLogger(__name__)

#: How long a command waits for the service's answer.
ANSWER_TIMEOUT_S = 15.0
#: Answers awaited at once (a page that clicks faster is told to wait).
MAX_PENDING = 32
#: How often each fleet's service is asked for its status, to know whether this login may command it (sooner
#: again while one has not answered), and how long its answer may take (no answer: the broker did not let
#: the request through, or no service is there).
PROBE_S, PROBE_AGAIN_S, PROBE_TIMEOUT_S = 10.0, 2.0, 5.0


def subscriptions(fleets: list[str]) -> list[str]:
    """The topics the page needs, per watched fleet, and every fleet's trajectories."""
    out = ["fm2gcs/+/trajectories/+"]
    for f in fleets:
        out += [f"fm2gcs/{f}/service/status", f"fm2gcs/{f}/vehicles/+/state", f"fm2gcs/{f}/flights/+/progress",
                f"fm2gcs/{f}/flights/+/result", f"fm2gcs/{f}/map", f"fm2gcs/{f}/replies/web/#"]
    return out


class BusListener:
    """Keeps ``view`` fed from the broker of ``broker``; :meth:`request` sends a request and awaits its answer."""

    def __init__(self, broker: BrokerConfig, view: FleetView) -> None:
        self.broker = broker
        self.view = view
        self.client: aiomqtt.Client | None = None
        self.client_id = f"fm2gcs-web-{secrets.token_hex(4)}"
        self._pending: dict[bytes, asyncio.Future] = {}
        self._accepted: dict[bytes, dict] = {}  # a pending request's "accepted" answer, while its result is awaited

    async def run(self) -> None:
        """Connect, subscribe and read until cancelled; after a broken connection, again with back-off.

        A cancel ends it however aiomqtt reports it: its calls wait with ``asyncio.wait_for``, which can lose a
        cancel, and its disconnect, cancelled against a frozen broker, fails 5 s later with an MqttError in the
        cancel's place; the reconnect loop would take either for an outage and go on for ever."""
        delay = 0.5
        while True:
            base = cancels_asked()
            try:
                async with aiomqtt.Client(self.broker.host, self.broker.port, identifier=self.client_id,
                                          protocol=aiomqtt.ProtocolVersion.V5, timeout=5, socket_options=NO_DELAY,
                                          **self.broker.client_options()) as client:
                    raise_if_cancelled_since(base)
                    for topic in subscriptions(list(self.view.fleets)):
                        await kept_cancel(client.subscribe(topic, qos=1), base)
                    self.client, self.view.bus_online, delay = client, True, 0.5
                    self.view.version += 1
                    logger.info("web: connected to the broker %s:%d", self.broker.host, self.broker.port)
                    async with asyncio.TaskGroup() as tg:
                        probe = tg.create_task(self._probe())
                        async for m in client.messages:
                            self._message(m)
                            raise_if_cancelled_since(base)
                        probe.cancel()
            except* aiomqtt.MqttError as eg:  # the connect's own, or the reading's as the probe's TaskGroup reports it
                raise_if_cancelled_since(base)  # not an outage: the end of the server, as aiomqtt reported it
                logger.warning("web: broker %s:%d: %s; again in %.1f s", self.broker.host, self.broker.port,
                               eg.exceptions[0], delay)
            finally:
                self.client = None
                if self.view.bus_online:
                    self.view.bus_online = False
                    self.view.version += 1
            await asyncio.sleep(delay)
            delay = min(delay * 2, self.broker.reconnect_max_s)

    def _message(self, m) -> None:
        payload = m.payload if isinstance(m.payload, (bytes, bytearray)) else str(m.payload).encode()
        topic = str(m.topic)
        if "/replies/web" in topic:
            corr = getattr(m.properties, "CorrelationData", None) if m.properties is not None else None
            fut = self._pending.get(corr) if isinstance(corr, bytes) else None
            if fut is not None and not fut.done():
                try:
                    answer = json.loads(payload)
                except ValueError:
                    return
                if isinstance(answer, dict) and answer.get("status") == "accepted":
                    self._accepted[corr] = answer
                elif isinstance(answer, dict):
                    fut.set_result(answer)
            return
        self.view.on_message(topic, bytes(payload), time.time())

    async def _probe(self) -> None:
        """Ask each fleet's service for its status now and then: answered, and taking commands, the page's
        buttons work; else they are disabled (a telemetry-only login, or service)."""
        base = cancels_asked()
        while True:
            answered = True
            for fleet in list(self.view.fleets):
                answer = await self.request(fleet, {"action": "status"}, PROBE_TIMEOUT_S)
                raise_if_cancelled_since(base)
                answered &= answer.get("status") == "result"
                self.view.set_commands(fleet, answer.get("status") == "result" and answer.get("commands") is True)
            await asyncio.sleep(PROBE_S if answered else PROBE_AGAIN_S)

    async def request(self, fleet: str, body: dict, timeout_s: float = ANSWER_TIMEOUT_S) -> dict:
        """Send ``body`` (a checked request) to ``fleet``'s service with this server's login; its final answer,
        or its "accepted" one when the result takes longer than ``timeout_s`` (an abort's comes once every
        vehicle is down), or an error answer saying why there is none."""
        client = self.client
        if client is None:
            return {"status": "error", "detail": "the bus is offline"}
        if len(self._pending) >= MAX_PENDING:
            return {"status": "error", "detail": "too many commands waiting for an answer"}
        corr = secrets.token_hex(8).encode()
        props = Properties(PacketTypes.PUBLISH)
        props.ResponseTopic, props.CorrelationData = f"fm2gcs/{fleet}/replies/web", corr
        fut = asyncio.get_running_loop().create_future()
        self._pending[corr] = fut
        base = cancels_asked()
        try:
            await kept_cancel(client.publish(f"fm2gcs/{fleet}/requests", json.dumps({**body, "id": corr.decode()}),
                                             qos=1, properties=props), base)
            return await within(fut, timeout_s)
        except TimeoutError:
            taken = self._accepted.get(corr)
            if taken is not None:  # an abort's result comes once every vehicle is down: minutes from height
                return {**taken, "detail": f"{taken.get('detail', '')} (its result not in yet after {timeout_s:g} s)"}
            return {"status": "error", "detail": f"no answer from the service within {timeout_s:g} s (is this "
                                                 "login allowed to send requests?)"}
        except aiomqtt.MqttError as e:
            return {"status": "error", "detail": f"not sent: {e}"}
        finally:
            self._pending.pop(corr, None)
            self._accepted.pop(corr, None)
