"""One asyncio MAVLink link per vehicle over UDP; one socket may carry many vehicles (PX4 SITL's 14550).

A :class:`MavlinkSocket` owns a UDP socket (listening, or sending to a fixed address), parses what
arrives, demultiplexes it by system id into :class:`VehicleLink` objects, sends the GCS heartbeat at
1 Hz, and records every packet in and out to a ``.tlog`` when asked.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable

from gcs.protocol.counters import LinkCounters
from gcs.protocol.framing import encode, new_parser, parse_datagram
from gcs.vehicles.connection import ConnectionSpec, LinkMode, parse_connection
from gcs.vehicles.errors import LinkTimeout, VehicleError
from gcs.protocol.px4 import GCS_COMPONENT_ID, GCS_SYSTEM_ID
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.signing import SigningKey, SigningState
from gcs.protocol.udp import open_datagram_endpoint
from gcs.vehicles import streams
from gcs.vehicles.telemetry import VehicleTelemetry, is_vehicle_heartbeat
from gcs.vehicles.tlog import TlogWriter
from gcs.protocol.tasks import cancel_and_wait, within

#: PX4 and QGroundControl call a link lost after this long without a heartbeat.
LINK_LOSS_S = 3.0
GCS_HEARTBEAT_HZ = 1.0
#: The shortest wait for an answer (a loopback round trip is well under a millisecond).
MIN_ANSWER_WAIT_S = 0.1
#: Loss estimate: each packet's weight decays by this per packet (about the last 200 packets count).
SEQ_DECAY = 0.995
#: Above this loss share a link is lossy (mission steps go twice).
LOSSY_RATIO = 0.05
#: Senders whose parser state is kept (a spray of source ports cannot grow the memory without bound).
MAX_SENDERS = 256

logger = logging.getLogger(__name__)


def build_gcs_heartbeat():
    """The heartbeat a ground station sends (QGroundControl's fields)."""
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)


class VehicleLink:
    """The ground station's link to one vehicle (one system id): its telemetry, sending, and waiting."""

    def __init__(self, sock: "MavlinkSocket", system_id: int, remote: tuple[str, int]) -> None:
        self.socket = sock
        self.system_id = system_id
        self.component_id = 1
        self.remote = remote
        self.telemetry = VehicleTelemetry(system_id)
        self.connected = True
        self.losses = 0          # times the link was lost
        self.recoveries = 0      # times it came back
        self.rtt_s: float | None = None  # smoothed request-answer round trip (mission and parameter steps)
        self._last_seq: dict[int, int] = {}      # per component: the last MAVLink sequence number heard
        self._seq_seen = self._seq_lost = 0.0    # decayed counts of packets heard and missing
        self._listeners: list[Callable] = []

    def now(self) -> float:
        """The socket's clock (monotonic seconds)."""
        return self.socket.now()

    def send(self, msg) -> None:
        """Send one message to the vehicle, from the GCS's system and component id."""
        self.socket.send(msg, self.remote)

    def heartbeat_age_s(self) -> float:
        """Seconds since the vehicle's last heartbeat."""
        return self.telemetry.age_s(self.telemetry.heartbeat_t_s, self.now())

    def silent_for(self, loss_s: float) -> bool:
        """No heartbeat for ``loss_s`` (PX4's and QGroundControl's link loss), unless the vehicle's timed
        messages still come and its own clock has run less than ``loss_s`` since that heartbeat: a lockstep
        simulator slowed by a busy machine sends its 1 Hz heartbeat less often in wall time, and is heard."""
        t = self.telemetry
        if self.heartbeat_age_s() <= loss_s:
            return False
        timed_recently = t.boot_t_s is not None and self.now() - t.boot_t_s <= loss_s
        slow_clock = (t.boot_s is not None and t.heartbeat_boot_s is not None
                      and t.boot_s - t.heartbeat_boot_s <= loss_s)
        return not (timed_recently and slow_clock)

    def on_message(self, callback: Callable) -> Callable[[], None]:
        """Call ``callback(msg)`` for every message from this vehicle; returns a function that stops it."""
        self._listeners.append(callback)
        return lambda: self._listeners.remove(callback) if callback in self._listeners else None

    async def wait_for(self, msg_type: str | tuple[str, ...], predicate=None, timeout_s: float = 1.0):
        """The next message of ``msg_type`` (and ``predicate``) from this vehicle; LinkTimeout otherwise."""
        types = (msg_type,) if isinstance(msg_type, str) else tuple(msg_type)
        return await self.wait_for_any(lambda m: m.get_type() in types and (predicate is None or predicate(m)),
                                       timeout_s, "/".join(types))

    async def wait_until(self, condition: Callable[[VehicleTelemetry], bool], timeout_s: float, what: str) -> None:
        """Wait until the telemetry satisfies ``condition`` (checked on every message)."""
        if not condition(self.telemetry):
            await self.wait_for_any(lambda m: condition(self.telemetry), timeout_s, what)

    def answer_wait_s(self, longest_s: float) -> float:
        """How long to wait for an answer before asking again: three measured round trips, at least
        :data:`MIN_ANSWER_WAIT_S`, at most ``longest_s`` (and ``longest_s`` before any is measured)."""
        return longest_s if self.rtt_s is None else min(longest_s, max(MIN_ANSWER_WAIT_S, 3.0 * self.rtt_s))

    def note_round_trip(self, rtt_s: float) -> None:
        """Fold one measured request-answer time into :attr:`rtt_s` (RFC 6298's smoothing, 1/8)."""
        self.rtt_s = rtt_s if self.rtt_s is None else 0.875 * self.rtt_s + 0.125 * rtt_s

    async def ask(self, send: Callable[[int], None], msg_type: str, predicate, longest_s: float, budget_s: float,
                  max_tries: int | None = None):
        """Send (``send(try_number)``, from 0) and wait for the answer, again while none comes: each wait
        a few measured round trips (:meth:`answer_wait_s`, at most ``longest_s``), the waits together at
        most ``budget_s``, at most ``max_tries`` sends. Returns (the answer or None, the sends made)."""
        end = self.now() + budget_s
        tries = 0
        while self.now() < end and (max_tries is None or tries < max_tries):
            sent = self.now()
            send(tries)
            tries += 1
            try:
                msg = await self.wait_for(msg_type, predicate, min(self.answer_wait_s(longest_s), max(0.01, end - self.now())))
            except LinkTimeout:
                continue
            self.note_round_trip(self.now() - sent)
            return msg, tries
        return None, tries

    def expect(self, predicate) -> asyncio.Future:
        """A future for the next message for which ``predicate(msg)`` holds, listening from now on
        (so an answer that arrives before the caller awaits is not missed). Cancel it to stop."""
        fut = asyncio.get_running_loop().create_future()

        def check(msg) -> None:
            if fut.done():
                return
            try:
                ok = predicate(msg)
            except Exception as e:  # a predicate that cannot read this message fails its waiter only
                fut.set_exception(e)
                return
            if ok:
                fut.set_result(msg)

        stop = self.on_message(check)
        fut.add_done_callback(lambda _: stop())
        return fut

    async def wait_for_any(self, predicate, timeout_s: float, what: str = "matching message"):
        """The next message of any type for which ``predicate(msg)`` holds; LinkTimeout naming ``what``."""
        try:
            return await within(self.expect(predicate), timeout_s)
        except TimeoutError:
            raise LinkTimeout(f"vehicle {self.system_id}: no {what} within {timeout_s:g} s") from None

    # ----- telemetry as async iterators (gcs.vehicles.streams) ----------------------------------
    def position(self):
        """``async for p in link.position()``: every GLOBAL_POSITION_INT as a GeoPoint (AMSL)."""
        return streams.position(self)

    def flight_mode(self):
        """``async for m in link.flight_mode()``: the PX4 mode at each change."""
        return streams.flight_mode(self)

    def armed(self):
        """``async for a in link.armed()``: the arming state at each change."""
        return streams.armed(self)

    def landed_state(self):
        """``async for s in link.landed_state()``: the landed state at each change."""
        return streams.landed_state(self)

    def status_text(self):
        """``async for severity, text in link.status_text()``: each whole STATUSTEXT."""
        return streams.status_text(self)

    @property
    def loss_ratio(self) -> float:
        """The share of this vehicle's packets lost on the way here lately, from the gaps in their MAVLink
        sequence numbers (as QGroundControl's link quality; duplicates and reordering are not losses)."""
        total = self._seq_seen + self._seq_lost
        return self._seq_lost / total if total > 0 else 0.0

    def _count_sequence(self, msg) -> None:
        comp, seq = msg.get_srcComponent(), msg.get_seq()
        last = self._last_seq.get(comp)
        self._last_seq[comp] = seq
        if last is None:
            return
        gap = (seq - last - 1) % 256
        if gap >= 128:  # a duplicate or a late packet, not a loss
            return
        self._seq_seen = self._seq_seen * SEQ_DECAY + 1.0
        self._seq_lost = self._seq_lost * SEQ_DECAY + gap

    def copies(self) -> int:
        """How many copies of each mission step and offboard setpoint to send: two on a link that loses
        more than :data:`LOSSY_RATIO` of its packets (each step's answer then fails less than a third as
        often; five setpoints in a row, PX4's COM_OF_LOSS_T at 5 Hz, are lost 300 times less often at 30 %),
        one otherwise."""
        return 2 if self.loss_ratio > LOSSY_RATIO else 1

    def _deliver(self, msg, t_s: float) -> None:
        self._count_sequence(msg)
        self.telemetry.update(msg, t_s)
        if msg.get_type() == "HEARTBEAT" and not self.connected:
            self.connected = True
            self.recoveries += 1
        for cb in list(self._listeners):
            cb(msg)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, owner: "MavlinkSocket") -> None:
        self.owner = owner

    def datagram_received(self, data: bytes, addr) -> None:
        try:
            self.owner._datagram(data, addr)
        except Exception:  # a bug of ours on one datagram must not stop the link: said once, counted
            self.owner.counters.handler_errors += 1
            if self.owner.counters.handler_errors == 1:
                logger.exception("handling a datagram from %s failed", addr)

    def error_received(self, exc) -> None:  # ICMP port unreachable while a vehicle is down: not fatal
        self.owner.send_errors += 1


class MavlinkSocket:
    """A UDP socket that carries the links of every vehicle heard on it.

    Use as ``async with MavlinkSocket(spec) as sock:``; ``await sock.vehicle(sysid)`` waits for a
    vehicle's first heartbeat and returns its :class:`VehicleLink`.
    """

    def __init__(self, spec: ConnectionSpec | str, tlog: TlogWriter | None = None,
                 heartbeat_hz: float = GCS_HEARTBEAT_HZ, link_loss_s: float = LINK_LOSS_S,
                 signing: SigningKey | None = None) -> None:
        self.spec = parse_connection(spec) if isinstance(spec, str) else spec
        self.tlog = tlog
        self.heartbeat_hz = heartbeat_hz
        self.link_loss_s = link_loss_s
        self.vehicles: dict[int, VehicleLink] = {}
        self.counters = LinkCounters()
        self.send_errors = 0
        self._mav = new_parser(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
        self._parsers: dict[tuple[str, int], M.MAVLink] = {}  # per sender, at most MAX_SENDERS
        self._impostors_seen: set[tuple[int, tuple]] = set()
        self._signing: SigningState | None = None
        #: the vehicle a ``udpout`` socket talks to, before it is heard (set by :meth:`vehicle`)
        self.expected_sysid: int | None = None
        if signing is not None:
            self.enable_signing(signing)
        self._transport = None
        self._tasks: list[asyncio.Task] = []
        self._new_vehicle = asyncio.Event()

    @staticmethod
    def now() -> float:
        """Monotonic seconds (the clock of every age and timeout)."""
        return time.monotonic()

    @property
    def local_port(self) -> int:
        """The port the socket is bound to."""
        return self._transport.get_extra_info("sockname")[1]

    async def __aenter__(self) -> "MavlinkSocket":
        local = (self.spec.host, self.spec.port) if self.spec.mode is LinkMode.LISTEN else ("0.0.0.0", 0)
        try:
            self._transport, _ = await open_datagram_endpoint(lambda: _Protocol(self), local)
        except OSError as e:
            raise VehicleError(f"cannot open {self.spec}: {e.strerror or e}") from None
        self._tasks = [asyncio.create_task(self._heartbeat_loop(), name="gcs-heartbeat"),
                       asyncio.create_task(self._watch_loop(), name="gcs-link-watch")]
        if self.spec.mode is LinkMode.SEND_TO:
            self.send(build_gcs_heartbeat(), (self.spec.host, self.spec.port))  # make the vehicle talk at once
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def close(self) -> None:
        """Stop the heartbeat and the watch, close the socket and the log's last packet is on disk."""
        await cancel_and_wait(*self._tasks)
        self._tasks = []
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    # ----- sending -----------------------------------------------------------------------------
    def send(self, msg, remote: tuple[str, int]) -> None:
        """Encode ``msg`` as the GCS and send it to ``remote`` (recorded in the tlog)."""
        if self._transport is None:
            raise VehicleError("the link is closed")
        if self._signing is not None and getattr(msg, "target_system", None) == 0:
            # signed for one vehicle, a broadcast would be obeyed by every vehicle holding the key if replayed
            raise VehicleError(f"{msg.get_type()} to every system (target 0) is never sent on a signed link")
        if self._signing is not None:
            self._signing.sign_for(self._mav, self._destination(msg, remote))
        buf = encode(self._mav, msg)
        self._transport.sendto(buf, remote)
        self.counters.tx_packets += 1
        if self.tlog is not None:
            self.tlog.write(buf)

    def _destination(self, msg, remote: tuple[str, int]) -> int:
        """The system a message goes to: its target, else the vehicle heard at ``remote``, else the one this
        socket expects (``udpout`` before the vehicle is heard: PX4's default system id 1 unless told)."""
        target = getattr(msg, "target_system", None)
        if target:
            return target
        for sysid, v in self.vehicles.items():
            if v.remote == remote:
                return sysid
        return self.expected_sysid or 1

    def _remotes(self) -> set[tuple[str, int]]:
        out = {v.remote for v in self.vehicles.values()}
        if self.spec.mode is LinkMode.SEND_TO:
            out.add((self.spec.host, self.spec.port))
        return out

    async def _heartbeat_loop(self) -> None:
        period = 1.0 / self.heartbeat_hz
        while True:
            for remote in self._remotes():
                self.send(build_gcs_heartbeat(), remote)
            await asyncio.sleep(period)

    async def _watch_loop(self) -> None:
        while True:
            await asyncio.sleep(0.1)
            for v in self.vehicles.values():
                if v.connected and v.silent_for(self.link_loss_s):
                    v.connected = False
                    v.losses += 1

    # ----- receiving ---------------------------------------------------------------------------
    def enable_signing(self, key: SigningKey) -> None:
        """Sign everything sent and accept only packets signed with ``key`` (MAVLink 2 signing; the
        streams' timestamps are shared by every sender's parser, so a replay from elsewhere is one too)."""
        self._signing = SigningState(key, self.counters, per_vehicle=True)
        for mav in (self._mav, *self._parsers.values()):
            self._signing.attach(mav)
        logger.info("signing on: key id %s", key.key_id)

    def _parser(self, addr) -> M.MAVLink:
        parser = self._parsers.pop(addr, None)  # most recent last: the oldest unknown sender goes first
        if parser is None:
            parser = new_parser()
            if self._signing is not None:
                self._signing.attach(parser)
            while len(self._parsers) >= MAX_SENDERS:
                del self._parsers[next(iter(self._parsers))]
        self._parsers[addr] = parser
        return parser

    def _datagram(self, data: bytes, addr) -> None:
        t = self.now()
        msgs, bad = parse_datagram(self._parser(addr), data)
        self.counters.bad_frames += bad
        if self.tlog is not None:
            self.tlog.write(data)
        for msg in msgs:
            self.counters.rx_packets += 1
            sysid = msg.get_srcSystem()
            v = self.vehicles.get(sysid)
            if v is None:
                if not is_vehicle_heartbeat(msg):
                    self.counters.foreign += 1
                    continue
                v = self.vehicles[sysid] = VehicleLink(self, sysid, addr)
                v.component_id = msg.get_srcComponent()
                self._new_vehicle.set()
            if addr != v.remote:
                if v.connected:  # a second source claiming a vehicle that is heard: dropped, counted, said
                    self.counters.impostors += 1
                    if (sysid, addr) not in self._impostors_seen and len(self._impostors_seen) < MAX_SENDERS:
                        self._impostors_seen.add((sysid, addr))
                        logger.warning("vehicle %d: packets claiming its system id from %s:%s (it speaks from "
                                       "%s:%s): dropped", sysid, *addr[:2], *v.remote[:2])
                    continue
                logger.info("vehicle %d: heard again, now from %s:%s", sysid, *addr[:2])
                v.remote = addr  # the vehicle was lost and speaks again from elsewhere (a reboot, a new radio)
            v._deliver(msg, t)

    async def _wait_heard(self, done: Callable[[], bool], timeout_s: float, what: Callable[[], str]) -> None:
        end = self.now() + timeout_s
        while not done():
            left = end - self.now()
            if left <= 0:
                raise LinkTimeout(f"{what()} on {self.spec} within {timeout_s:g} s")
            self._new_vehicle.clear()
            try:
                await within(self._new_vehicle.wait(), left)
            except TimeoutError:
                pass

    async def vehicle(self, system_id: int | None = None, timeout_s: float = 10.0) -> VehicleLink:
        """The link of vehicle ``system_id`` (the first vehicle heard if None), after its first heartbeat."""
        def heard() -> bool:
            return bool(self.vehicles) if system_id is None else system_id in self.vehicles

        who = "any vehicle" if system_id is None else f"vehicle {system_id}"
        if system_id is not None and self.expected_sysid is None:
            self.expected_sysid = system_id
        await self._wait_heard(heard, timeout_s, lambda: f"no heartbeat from {who}")
        return self.vehicles[system_id] if system_id is not None else next(iter(self.vehicles.values()))

    async def wait_vehicles(self, count: int, timeout_s: float = 10.0) -> list[VehicleLink]:
        """Wait until ``count`` vehicles have been heard; their links by system id."""
        await self._wait_heard(lambda: len(self.vehicles) >= count, timeout_s,
                               lambda: f"heard {len(self.vehicles)} of {count} vehicles")
        return [self.vehicles[k] for k in sorted(self.vehicles)]
