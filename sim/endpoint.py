"""The MAVLink face of a simulated vehicle: two UDP links (GCS and API), commands, parameters and
offboard setpoints over an :class:`~sim.autopilot.Autopilot`; missions go to its
:class:`~sim.mission_server.MissionServer`, messages are built by :mod:`sim.messages`.
"""

from __future__ import annotations

import asyncio
import math

from gcs.protocol.px4 import PX4_PARAM_RANGES, CommandResult, param_float_to_value, param_value_to_float
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.signing import SigningKey, SigningState
from gcs.protocol.udp import open_datagram_endpoint
from sim.autopilot import ACCEPTED, DENIED, FAILED, Autopilot, _int
from sim.messages import API_STREAMS_HZ, BUILDERS, GCS_STREAMS_HZ, REQUESTABLE, build_statustext_chunks
from sim.mission_server import MissionServer
from sim.udp_link import SimLink

DUPLICATE_WINDOW_S = 1.0
#: The longest message interval a ground station may ask for (MESSAGE_INTERVAL.interval_us is an int32).
MAX_INTERVAL_US = 2**31 - 1
#: PX4 starts its streams 0-2.4 s after boot, the heartbeat first; GPS_GLOBAL_ORIGIN comes once among them.
ORIGIN_SENT_AFTER_S = 1.0


class SimVehicle:
    """A simulated PX4 vehicle: an autopilot behind a GCS link and an API link."""

    def __init__(self, ap: Autopilot, gcs_local: tuple[str, int], gcs_remote: tuple[str, int],
                 api_local: tuple[str, int] | None, api_remote: tuple[str, int] | None, clock) -> None:
        self.ap = ap
        self._text_id = 0  # STATUSTEXT.id of the last chunked text
        self.clock = clock
        self.local = {"gcs": gcs_local, "api": api_local}
        self.links: dict[str, SimLink] = {"gcs": SimLink(self, "gcs", gcs_remote, GCS_STREAMS_HZ)}
        if api_local is not None and api_remote is not None:
            self.links["api"] = SimLink(self, "api", api_remote, API_STREAMS_HZ)
        self.missions = MissionServer(self)
        self.signing_key: SigningKey | None = None
        self._origin_sent = False  # PX4 sends GPS_GLOBAL_ORIGIN once, at boot (and then only on request)

    async def open(self) -> None:
        """Bind the links' sockets."""
        for name, link in self.links.items():
            await open_datagram_endpoint(lambda link=link: link, self.local[name])

    def local_port(self, name: str) -> int | None:
        """The UDP port link ``name`` ("gcs" or "api") is bound to (the OS's choice when asked for 0), None
        for a link the vehicle does not have or has not opened."""
        link = self.links.get(name)
        if link is None or link.transport is None:
            return None
        return link.transport.get_extra_info("sockname")[1]

    def close(self) -> None:
        """Close the sockets."""
        for link in self.links.values():
            if link.transport is not None:
                link.transport.close()

    def tick(self, now_s: float, dt_s: float) -> None:
        """Physics, events, then streams."""
        ap = self.ap
        ap.tick(now_s, dt_s)
        if not self._origin_sent and now_s - ap.boot_s >= ORIGIN_SENT_AFTER_S:
            self._origin_sent = True
            self._broadcast(BUILDERS[M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN](ap, now_s))
        self._send_texts()
        while ap.reached:
            self._broadcast(M.MAVLink_mission_item_reached_message(ap.reached.pop(0)))
        for link in self.links.values():
            link.stream(now_s)
            self.missions.timers(link, now_s)

    def _send_texts(self) -> None:
        ap = self.ap
        while ap.texts:
            sev, text = ap.texts.pop(0)
            self._text_id = self._text_id % 65535 + 1
            for msg in build_statustext_chunks(sev, text, self._text_id):
                self._broadcast(msg)

    def _broadcast(self, msg) -> None:
        for link in self.links.values():
            link.send(msg)

    # ----- incoming --------------------------------------------------------------------------
    def handle(self, link: SimLink, msg) -> None:
        """Dispatch one received message."""
        t = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.ap.system_id):
            link.counters.ignored += 1
            return
        now = self.clock()
        link.peer = (msg.get_srcSystem(), msg.get_srcComponent())
        fn = getattr(self, f"_on_{t.lower()}", None) or getattr(self.missions, f"on_{t.lower()}", None)
        if fn is not None:
            fn(link, msg, now)
        elif t == "HEARTBEAT":
            for other in self.links.values():  # PX4 forwards a GCS heartbeat to its other links
                if other is not link:
                    other.send(msg)

    def _ack(self, link, command: int, result: int) -> None:
        link.send(M.MAVLink_command_ack_message(command, result, 0, 0, *link.peer))

    def _on_command_long(self, link, msg, now) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(link, msg.command, p, now, None)

    def _on_command_int(self, link, msg, now) -> None:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        if msg.frame != M.MAV_FRAME_GLOBAL_INT:
            self._ack(link, msg.command, CommandResult.UNSUPPORTED_MAV_FRAME)
            return
        self._command(link, msg.command, p, now, msg.frame)

    def _command(self, link, command: int, p, now: float, frame) -> None:
        key = (command, tuple(map(repr, p)), frame)  # repr: NaN parameters compare equal
        if link.last_command and link.last_command[0] == key and now - link.last_command[1] < DUPLICATE_WINDOW_S:
            for r in link.last_command[2]:
                self._ack(link, command, r)  # a retry: same answer, not executed twice
            return
        results = self._execute(link, command, p, now, frame)
        link.last_command = (key, now, results)
        # PX4's texts come just before the final answer they explain (DO_SET_MODE: after its first ack)
        for r in results[:-1]:
            self._ack(link, command, r)
        self._send_texts()
        self._ack(link, command, results[-1])

    def _execute(self, link, command: int, p, now: float, frame) -> list[int]:
        ap = self.ap
        if command in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            mid = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else _int(p[0], -1)
            if mid not in REQUESTABLE:
                return [DENIED]
            link.send(BUILDERS[mid](ap, now))
            return [ACCEPTED]
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, us = _int(p[0], -1), p[1]
            if mid not in BUILDERS or mid == M.MAVLINK_MSG_ID_HEARTBEAT or mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                return [FAILED]
            if not (math.isfinite(us) and -1 <= us <= MAX_INTERVAL_US):
                return [DENIED]  # an interval that is no rate
            if us < 0:
                link.intervals_s[mid] = 0.0
            elif us > 0:
                link.intervals_s[mid] = us / 1e6
            link.next_due_s.setdefault(mid, now)
            return [ACCEPTED]
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = _int(p[0], -1)
            if not 0 <= mid <= 0xFFFF:
                return [FAILED]
            iv = link.intervals_s.get(mid, 0.0)
            link.send(M.MAVLink_message_interval_message(mid, int(iv * 1e6) if iv > 0 else -1))
            return [ACCEPTED]
        return ap.command(command, p, now, frame)

    def _on_set_position_target_local_ned(self, link, msg, now) -> None:
        ok = msg.coordinate_frame == M.MAV_FRAME_LOCAL_NED and self.ap.offboard_local(
            msg.type_mask, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), msg.yaw, now)
        if not ok:
            link.counters.refused_setpoints += 1

    def _on_set_position_target_global_int(self, link, msg, now) -> None:
        if not self.ap.offboard_global(msg.coordinate_frame, msg.type_mask, msg.lat_int, msg.lon_int, msg.alt,
                                       (msg.vx, msg.vy, msg.vz), msg.yaw, now):
            link.counters.refused_setpoints += 1

    # ----- signing (PX4: a key set by SETUP_SIGNING on any link when none is set; once set, only a
    # SETUP_SIGNING signed with it gets through, to change the key or, all zeros, to turn signing off)
    def enable_signing(self, key: SigningKey) -> None:
        """Sign on every link with ``key``; packets not signed with it are refused and counted per link."""
        streams: dict = {}
        self.signing_key = key
        for link in self.links.values():
            SigningState(key, link.counters, streams=streams).attach(link.parser)

    def disable_signing(self) -> None:
        """Signing off: nothing signed, everything accepted."""
        self.signing_key = None
        for link in self.links.values():
            SigningState.detach(link.parser)

    def _on_setup_signing(self, link, msg, now) -> None:
        if msg.target_system not in (0, self.ap.system_id):
            return
        secret = bytes(msg.secret_key)
        if secret == bytes(32) and msg.initial_timestamp == 0:
            if self.signing_key is not None:  # it got here, so it was signed with the key: off
                self.disable_signing()
                self.ap.say("MAVLink signing disabled")
            return
        self.enable_signing(SigningKey(secret))
        self.ap.say(f"MAVLink signing enabled: key id {self.signing_key.key_id}")

    def _on_ping(self, link, msg, now) -> None:
        if msg.target_system == 0:
            link.send(M.MAVLink_ping_message(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    # ----- parameters ------------------------------------------------------------------------
    def _param_msg(self, name: str, index: int):
        value, ptype = self.ap.params[name]
        return M.MAVLink_param_value_message(name.encode(), param_value_to_float(value, ptype), ptype,
                                             len(self.ap.params), index)

    def _on_param_request_list(self, link, msg, now) -> None:
        for i, name in enumerate(sorted(self.ap.params)):
            link.send(self._param_msg(name, i))

    def _param_name(self, raw) -> str:
        return raw.decode("ascii", "ignore").rstrip("\x00") if isinstance(raw, bytes) else str(raw).rstrip("\x00")

    def _on_param_request_read(self, link, msg, now) -> None:
        names = sorted(self.ap.params)
        name = self._param_name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                link.send(self._param_msg(names[msg.param_index], msg.param_index))
            else:
                link.counters.ignored += 1  # PX4: no answer
        elif name in self.ap.params:
            link.send(self._param_msg(name, names.index(name)))
        else:
            link.counters.ignored += 1

    def _on_param_set(self, link, msg, now) -> None:
        name = self._param_name(msg.param_id)
        if name not in self.ap.params:
            return  # PX4: unknown name, no reply
        ptype = self.ap.params[name][1]
        value = param_float_to_value(msg.param_value, ptype)
        low, high = PX4_PARAM_RANGES[name]
        if not (math.isfinite(float(value)) and low <= value <= high):  # refused: the kept value answers
            link.counters.ignored += 1
            self.ap.say(f"param {name}: {value} refused, outside {low:g}..{high:g}", M.MAV_SEVERITY_WARNING)
            self._send_texts()
        else:
            self.ap.params[name] = (value, ptype)
        link.send(self._param_msg(name, sorted(self.ap.params).index(name)))
