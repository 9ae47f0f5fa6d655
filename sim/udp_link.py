"""One UDP link of a simulated vehicle (PX4 has a GCS link and an API link): its socket, parser,
streams and the faults injected on it (loss, delay, duplication, a cut)."""

from __future__ import annotations

import asyncio
import logging
import random
import time
from typing import TYPE_CHECKING
from dataclasses import dataclass

from gcs.protocol.counters import LinkCounters
from gcs.protocol.framing import encode, new_parser, parse_datagram
from gcs.protocol.px4 import AUTOPILOT_COMPONENT_ID
from gcs.protocol.px4 import MAVLINK as M
from sim.messages import BUILDERS

if TYPE_CHECKING:
    from sim.endpoint import SimVehicle


logger = logging.getLogger(__name__)

#: A link answers its peer (the first sender of a valid MAVLink frame) and no one else until that peer
#: has been silent this long (wall seconds: a ground station that restarts on a new port is answered
#: again, one that speaks keeps its link; a forged sender is kept out by signing, not by this).
PEER_SILENCE_S = 3.0


@dataclass
class LinkFaults:
    """Faults injected on one link, both directions: loss probability, delay, duplication, a cut (now,
    or ``cut_after_arming_s`` simulated seconds after the vehicle armed; 0: never) that lasts
    ``cut_for_s`` simulated seconds (0: for good, as a radio out of range); ``max_stream_hz`` caps the
    streams as a slow radio's data rate caps PX4's."""

    loss: float = 0.0
    delay_s: float = 0.0
    duplicate: float = 0.0
    cut: bool = False
    cut_after_arming_s: float = 0.0
    cut_for_s: float = 0.0
    max_stream_hz: float = 0.0  #: every stream at most this often, whatever is asked (a radio's data rate; 0: none)


class SimLink(asyncio.DatagramProtocol):
    """One UDP link of a vehicle: its own socket, remote address, MAVLink parser, faults and streams."""

    def __init__(self, vehicle: SimVehicle, name: str, remote: tuple[str, int], streams_hz: dict[int, float]):
        self.vehicle = vehicle
        self.name = name
        self.remote = remote
        self.faults = LinkFaults()
        self.counters = LinkCounters()
        self.transport: asyncio.DatagramTransport | None = None
        self.parser = new_parser(vehicle.ap.system_id, AUTOPILOT_COMPONENT_ID)
        self.intervals_s = {mid: 1.0 / hz for mid, hz in streams_hz.items()}
        self.next_due_s = {mid: 0.0 for mid in self.intervals_s}
        self.transfer = None  # the mission transfer under way (sim.mission_server)
        self.last_command: tuple | None = None
        self.legacy_items = False
        self.last_upload: tuple[int, int] | None = None  # (mission type, count) of the last completed upload
        self.peer = (255, 190)  # system and component of whoever spoke last (acks go to them)
        self._peer_heard_s: float | None = None  # wall time of the peer's last valid frame
        self._cut_since_s: float | None = None   # simulated time the current cut began

    # transport
    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        f = self.faults
        if self.is_cut() or (f.loss and random.random() < f.loss):
            self.counters.dropped += 1
            return
        if f.delay_s:
            asyncio.get_running_loop().call_later(f.delay_s, self._receive, data, addr)
        else:
            self._receive(data, addr)

    def _receive(self, data: bytes, addr) -> None:
        msgs, bad = parse_datagram(self.parser, data)
        self.counters.bad_frames += bad
        if not msgs:
            return  # what does not parse never changes who the link answers
        now = time.monotonic()
        if addr != self.remote:
            if self._peer_heard_s is not None and now - self._peer_heard_s < PEER_SILENCE_S:
                self.counters.foreign += len(msgs)  # another sender while the peer speaks: not ours
                return
            self.remote = addr  # the first peer with a valid frame, or a new one once the last fell silent
        self._peer_heard_s = now
        for msg in msgs:
            self.counters.rx_packets += 1
            try:
                self.vehicle.handle(self, msg)
            except Exception as e:  # never let one message crash the vehicle; a bug of ours, said once
                self.counters.handler_errors += 1
                if self.counters.handler_errors == 1:
                    logger.exception("vehicle %d: handling %s failed", self.vehicle.ap.system_id, msg.get_type())
                self.vehicle.ap.say(f"sim: ignored {msg.get_type()}: {type(e).__name__}", M.MAV_SEVERITY_WARNING)

    def is_cut(self) -> bool:
        """The link is cut now (its fault says so, or the vehicle has been armed long enough, and the
        cut has not yet lasted ``cut_for_s``)."""
        f = self.faults
        now = self.vehicle.clock()
        armed_at = self.vehicle.ap.armed_at_s
        if not f.cut and f.cut_after_arming_s > 0 and armed_at is not None and now - armed_at >= f.cut_after_arming_s:
            f.cut, f.cut_after_arming_s = True, 0.0  # once per fault
        if f.cut and self._cut_since_s is None:
            self._cut_since_s = now
        if f.cut and f.cut_for_s > 0 and now - self._cut_since_s >= f.cut_for_s:
            f.cut, f.cut_for_s = False, 0.0  # the radio is back
        if not f.cut:
            self._cut_since_s = None
        return f.cut

    def send(self, msg) -> None:
        """Encode and send one message to the link's remote (subject to the faults)."""
        if self.transport is None:
            return
        buf = encode(self.parser, msg)
        f = self.faults
        if self.is_cut() or (f.loss and random.random() < f.loss):
            self.counters.dropped += 1
            return
        copies = 2 if f.duplicate and random.random() < f.duplicate else 1
        for _ in range(copies):
            if f.delay_s:
                asyncio.get_running_loop().call_later(f.delay_s, self._sendto, buf)
            else:
                self._sendto(buf)

    def _sendto(self, buf: bytes) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.sendto(buf, self.remote)
            self.counters.tx_packets += 1

    def stream(self, now_s: float) -> None:
        """Send every stream that is due."""
        ap = self.vehicle.ap
        least = 1.0 / self.faults.max_stream_hz if self.faults.max_stream_hz > 0 else 0.0
        for mid, interval in self.intervals_s.items():
            if least and interval > 0:
                interval = max(interval, least)
            if interval > 0 and now_s >= self.next_due_s[mid]:
                self.next_due_s[mid] = max(self.next_due_s[mid] + interval, now_s)
                self.send(BUILDERS[mid](ap, now_s))


