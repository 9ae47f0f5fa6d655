"""The service's MQTT connection (aiomqtt, MQTT 5): connect with a last will, say ``online`` (retained),
republish the retained vehicle statuses, subscribe to requests, send what is queued; on a broker outage
reconnect with back-off and keep the answers queued meanwhile; on cancellation say ``offline`` first."""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import socket
from collections import deque
from dataclasses import dataclass

import aiomqtt
from paho.mqtt.packettypes import PacketTypes
from paho.mqtt.properties import Properties

from gcs.service.config import ServiceConfig
from gcs.service.topics import Topics, valid_topic
from gcs.protocol.tasks import cancels_asked, kept_cancel, raise_if_cancelled_since, within

logger = logging.getLogger(__name__)

#: Answers and events kept while the broker is away (the oldest dropped beyond, and counted).
MAX_QUEUED = 10_000
OFFLINE_PUBLISH_S = 2.0
CLOSE_S = 2.0
#: Pending publishes above which aiomqtt warns (a line each): a fleet of 255 vehicles' states and a flight's own.
PENDING_PUBLISHES_WARN = 1000


@dataclass(frozen=True)
class Outgoing:
    """One message to publish; ``correlation`` is MQTT 5 correlation data to send back."""

    topic: str
    payload: bytes
    qos: int = 1
    retain: bool = False
    correlation: bytes | None = None


#: Small messages sent at once: with Nagle's algorithm a QoS 1 answer waited for the broker's delayed
#: ACK of the one before, 40 ms a hop (a status answer took 88 ms on loopback, measured with
#: ``fm2gcs bench fuzz``).
NO_DELAY = ((socket.IPPROTO_TCP, socket.TCP_NODELAY, 1),)


def status_payload(online: bool, counters: dict | None = None) -> bytes:
    """The service's status message."""
    return json.dumps({"status": "online" if online else "offline", **({"counters": counters} if counters else {})}).encode()


def _disconnect_reason(client) -> str | None:
    """The reason a broker gave for ending a live session (aiomqtt keeps it only on its private future; a
    MqttCodeError such as "[code:142] Session taken over"), or None."""
    fut = getattr(client, "_disconnected", None)
    if isinstance(fut, asyncio.Future) and fut.done() and not fut.cancelled() and fut.exception() is not None:
        return str(fut.exception())
    return None


class Bus:
    """The MQTT side of the service: :meth:`run` until cancelled; :meth:`send` and :meth:`send_state` from
    anywhere in the loop; received requests go to ``on_message(message)``."""

    def __init__(self, cfg: ServiceConfig, on_message) -> None:
        self.cfg = cfg
        self.topics = Topics(cfg.fleet)
        self.on_message = on_message
        self.queue: deque[Outgoing] = deque()
        self.retained: dict[str, Outgoing] = {}  # republished on every (re)connection
        self.client: aiomqtt.Client | None = None
        self.connected = asyncio.Event()
        self._wake = asyncio.Event()
        self.connections = 0
        self.dropped = 0
        self.counters: dict = {}
        self.subscriptions: list[str] = [self.topics.requests]
        self.client_id = cfg.client_id or f"fm2gcs-serve-{cfg.fleet}-{secrets.token_hex(4)}"
        #: Set by the service as it ends, before it cancels :meth:`run`: a cancel that aiomqtt turns into a
        #: time-out (Python 3.11's wait_for), or that a failing session's TaskGroup reports as an MqttError,
        #: must still end the reconnect loop.
        self.stopping = False

    def send(self, out: Outgoing) -> None:
        """Queue a message (kept through a broker outage, up to MAX_QUEUED); retained ones are also
        remembered and republished after a reconnection."""
        if not valid_topic(out.topic):  # never reached by a checked request: a bug of ours, not a crash
            self.counters["bad_topics"] = self.counters.get("bad_topics", 0) + 1
            logger.error("not published: topic %r is not one to publish on", out.topic[:120])
            return
        if out.retain and out.payload:
            self.retained[out.topic] = out
        elif out.retain:  # an empty retained message clears the topic: nothing to republish
            self.retained.pop(out.topic, None)
        if len(self.queue) >= MAX_QUEUED:
            self.queue.popleft()
            self.dropped += 1
        self.queue.append(out)
        self._wake.set()

    def send_state(self, topic: str, payload: bytes) -> None:
        """A QoS 0 state: sent now when connected, else skipped (the next one comes soon)."""
        client = self.client
        if client is not None and self.connected.is_set():
            asyncio.get_running_loop().create_task(self._publish_quietly(client, Outgoing(topic, payload, 0)))

    async def _publish_quietly(self, client, out: Outgoing) -> None:
        try:
            await client.publish(out.topic, out.payload, qos=out.qos, retain=out.retain)
        except aiomqtt.MqttError:
            pass  # a state lost to an outage: the next one replaces it

    def _client(self) -> aiomqtt.Client:
        b = self.cfg.broker
        will = aiomqtt.Will(self.topics.service_status, status_payload(False), qos=1, retain=True)
        client = aiomqtt.Client(b.host, b.port, identifier=self.client_id, will=will,
                                protocol=aiomqtt.ProtocolVersion.V5, timeout=5, socket_options=NO_DELAY,
                                **b.client_options())
        # a fleet's states go out together each state tick: aiomqtt logs a warning per publish above its default
        # of 10 pending (a hundred vehicles: 11,000 lines in two minutes); each waits at most the 5 s timeout
        client.pending_calls_threshold = PENDING_PUBLISHES_WARN
        return client

    async def _send_queued(self, client) -> None:
        base = cancels_asked()
        while self.queue:
            out = self.queue[0]
            props = None
            if out.correlation is not None:
                props = Properties(PacketTypes.PUBLISH)
                props.CorrelationData = out.correlation
            try:
                await kept_cancel(client.publish(out.topic, out.payload, qos=out.qos, retain=out.retain,
                                                  properties=props), base)
            except ValueError as e:  # paho will not send it (its topic or size): dropped and counted, never a crash
                self.counters["bad_topics"] = self.counters.get("bad_topics", 0) + 1
                logger.error("not published on %r: %s", out.topic[:120], e)
            self.queue.popleft()  # only once the broker has it: an outage keeps it queued

    async def _sender(self, client) -> None:
        base = cancels_asked()
        while True:
            await self._send_queued(client)
            raise_if_cancelled_since(base)
            self._wake.clear()
            await self._wake.wait()

    async def _receiver(self, client) -> None:
        base = cancels_asked()
        async for message in client.messages:
            try:
                await self.on_message(message)
            except Exception:  # a bug of ours must not stop the service: logged with its traceback
                logger.exception("request handler failed on a message on %s", message.topic)
            raise_if_cancelled_since(base)

    async def run(self) -> None:
        """Stay connected until cancelled."""
        delay = 0.5
        while True:
            client = self._client()
            base = cancels_asked()
            try:
                await client.__aenter__()
            except aiomqtt.MqttError as e:
                raise_if_cancelled_since(base)  # aiomqtt's connect may have swallowed the service's end
                self._raise_if_stopping()
                self._lost(e, delay)
            else:
                try:
                    await self._session(client, base)
                except* aiomqtt.MqttError as eg:  # no cancel count here: the session's TaskGroup leaves one itself
                    self._raise_if_stopping()
                    self._lost(eg.exceptions[0], delay, client)
                finally:
                    if self.connected.is_set():
                        delay = 0.5
                    self.connected.clear()
                    self.client = None
                    await self._close(client)
            await asyncio.sleep(delay)
            delay = min(delay * 2, self.cfg.broker.reconnect_max_s)

    def _raise_if_stopping(self) -> None:
        if self.stopping:
            raise asyncio.CancelledError("the service is ending")

    def _lost(self, error: Exception, delay: float, client=None) -> None:
        reason = _disconnect_reason(client)
        if reason is not None:  # the broker ended a live session: a client taking our id does exactly this
            self.counters["sessions_ended_by_broker"] = self.counters.get("sessions_ended_by_broker", 0) + 1
            logger.error("broker %s:%d ended the session (%s): if this repeats, another client is using this "
                         "service's client id %r (session taken over)", self.cfg.broker.host, self.cfg.broker.port,
                         reason, self.client_id)
        logger.warning("broker %s:%d: %s; again in %.1f s", self.cfg.broker.host, self.cfg.broker.port, error, delay)

    async def _session(self, client, base: int) -> None:
        """One connection: subscribe, say online (so that a request sent on seeing ``online`` is heard),
        republish the retained messages, then send and receive until
        the connection breaks (MqttError) or the service ends (cancelled: what is queued goes out, then
        ``offline``). ``base``: the connection task's count of cancels asked before it connected."""
        self.client = client
        self.connections += 1
        logger.info("connected to the broker %s:%d (connection %d, client id %s)", self.cfg.broker.host,
                    self.cfg.broker.port, self.connections, self.client_id)
        try:
            raise_if_cancelled_since(base)  # a stop asked for while connecting
            for topic in self.subscriptions:
                await kept_cancel(client.subscribe(topic, qos=1), base)
            await kept_cancel(client.publish(self.topics.service_status, status_payload(True, self.counters),
                                              qos=1, retain=True), base)
            for out in list(self.retained.values()):
                self.queue.appendleft(out)
            self.connected.set()
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._sender(client))
                tg.create_task(self._receiver(client))
        except BaseException as e:
            if not (isinstance(e, asyncio.CancelledError) or (self.stopping and _only_mqtt_errors(e))):
                raise
            # The service ends, however the session saw it (a cancel, or the time-out of a call that lost
            # it): answers and results queued before the end go out first, then offline, each bounded.
            await self._flush(client)
            await self._say_offline(client)
            if isinstance(e, asyncio.CancelledError):
                raise
            raise asyncio.CancelledError("the service is ending") from e

    async def _close(self, client) -> None:
        """Disconnect, CLOSE_S at most: aiomqtt waits for the end of the connection without a bound, and paho
        ends it only once its DISCONNECT is written, which a socket full towards a dead broker may never allow."""
        try:
            await within(client.__aexit__(None, None, None), CLOSE_S)
        except (aiomqtt.MqttError, TimeoutError) as e:
            logger.warning("broker %s:%d: no clean disconnect (%s)", self.cfg.broker.host, self.cfg.broker.port,
                           e or "timed out")

    async def _flush(self, client) -> None:
        """Send what is queued, for OFFLINE_PUBLISH_S at most (the service is ending)."""
        try:
            await within(self._send_queued(client), OFFLINE_PUBLISH_S)
        except (aiomqtt.MqttError, TimeoutError):
            logger.warning("%d messages not sent before the end", len(self.queue))

    async def _say_offline(self, client) -> None:
        try:
            await within(client.publish(self.topics.service_status, status_payload(False, self.counters),
                                        qos=1, retain=True), OFFLINE_PUBLISH_S)
        except (aiomqtt.MqttError, TimeoutError):
            logger.warning("could not say offline: the broker's last will will")


def _only_mqtt_errors(e: BaseException) -> bool:
    """True when ``e`` is an MqttError, or a group of nothing but MqttErrors and cancels (a session's
    TaskGroup reports a failing sender or receiver so)."""
    if isinstance(e, BaseExceptionGroup):
        return all(_only_mqtt_errors(x) or isinstance(x, asyncio.CancelledError) for x in e.exceptions)
    return isinstance(e, aiomqtt.MqttError)
