"""The MAVLink face of a simulated vehicle: two UDP links (GCS and API), streams, commands,
parameters and the mission server, over an :class:`~sim.autopilot.Autopilot`.

Message builders are small pure functions of the autopilot's state (``build_*``), callable
without a socket.
"""

from __future__ import annotations

import asyncio
import math
import random
from dataclasses import dataclass, field

from gcs.protocol.px4 import (AUTOPILOT_COMPONENT_ID, PX4_CAPABILITIES, PX4_FLIGHT_SW_VERSION, SENSORS_OK, CommandResult, FlightMode,
                     base_mode, param_float_to_value, param_value_to_float)
from gcs.protocol.framing import encode, new_parser, parse_datagram
from gcs.protocol.px4 import MAVLINK as M
from sim.autopilot import ACCEPTED, DENIED, FAILED, Autopilot, MissionItem, _int

RE_REQUEST_S = 0.26
TRANSFER_TIMEOUT_S = 5.0
DUPLICATE_WINDOW_S = 1.0


@dataclass
class LinkFaults:
    """Faults injected on one link, both directions: loss probability, delay, duplication, a cut."""

    loss: float = 0.0
    delay_s: float = 0.0
    duplicate: float = 0.0
    cut: bool = False


@dataclass
class LinkCounters:
    """What a link has seen."""

    rx_packets: int = 0
    tx_packets: int = 0
    bad_frames: int = 0
    dropped: int = 0
    ignored: int = 0
    refused_setpoints: int = 0


# ----- pure message builders ------------------------------------------------------------------
def build_heartbeat(ap: Autopilot, now_s: float):
    """HEARTBEAT as PX4 sends it."""
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base_mode(ap.mode, ap.armed),
                                       ap.mode.custom_mode, int(ap.system_status(now_s)), 3)


def build_sys_status(ap: Autopilot, now_s: float):
    """SYS_STATUS with sensor and pre-arm health bits."""
    health = SENSORS_OK if ap.checks_pass(now_s) else SENSORS_OK & ~M.MAV_SYS_STATUS_PREARM_CHECK
    volt = int(ap.battery.voltage_v * 1000)
    return M.MAVLink_sys_status_message(SENSORS_OK, SENSORS_OK, health, 250, volt, 1000 if ap.armed else 100,
                                        int(ap.battery.remaining * 100), 0, 0, 0, 0, 0, 0)


def _lla(ap: Autopilot):
    return ap.frame.to_geodetic(ap.position_ned)


def build_global_position_int(ap: Autopilot, now_s: float):
    """GLOBAL_POSITION_INT: AMSL and above-home altitude in mm, NED velocity in cm/s."""
    lat, lon, alt = _lla(ap)
    k = ap.kin
    hdg = int((math.degrees(k.yaw_rad) % 360) * 100)
    return M.MAVLink_global_position_int_message(int((now_s - ap.boot_s) * 1000) & 0xFFFFFFFF, int(round(lat * 1e7)),
                                                 int(round(lon * 1e7)), int(round(alt * 1000)), int(round(-k.d_m * 1000)),
                                                 int(k.vn_mps * 100), int(k.ve_mps * 100), int(k.vd_mps * 100), hdg)


def build_gps_raw_int(ap: Autopilot, now_s: float):
    """GPS_RAW_INT: a 3-D fix with 12 satellites."""
    lat, lon, alt = _lla(ap)
    k = ap.kin
    return M.MAVLink_gps_raw_int_message(int((now_s - ap.boot_s) * 1e6), M.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                         int(round(lon * 1e7)), int(round(alt * 1000)), 70, 100,
                                         int(math.hypot(k.vn_mps, k.ve_mps) * 100), 65535, 12)


def build_local_position_ned(ap: Autopilot, now_s: float):
    """LOCAL_POSITION_NED about home."""
    k = ap.kin
    return M.MAVLink_local_position_ned_message(int((now_s - ap.boot_s) * 1000) & 0xFFFFFFFF, k.n_m, k.e_m, k.d_m,
                                                k.vn_mps, k.ve_mps, k.vd_mps)


def build_attitude(ap: Autopilot, now_s: float):
    """ATTITUDE: level, with the yaw (a kinematic model has no tilt)."""
    return M.MAVLink_attitude_message(int((now_s - ap.boot_s) * 1000) & 0xFFFFFFFF, 0.0, 0.0, ap.kin.yaw_rad, 0.0, 0.0, 0.0)


def build_extended_sys_state(ap: Autopilot, now_s: float):
    """EXTENDED_SYS_STATE: multicopter, landed state."""
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_MC, int(ap.landed_state))


def build_home_position(ap: Autopilot, now_s: float):
    """HOME_POSITION, with the local frame's origin at home."""
    h = ap.home
    return M.MAVLink_home_position_message(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                           int(round(h.alt_amsl_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                           0.0, 0.0, 0.0, int((now_s - ap.boot_s) * 1e6))


def build_gps_global_origin(ap: Autopilot, now_s: float):
    """GPS_GLOBAL_ORIGIN: the EKF origin (home here)."""
    h = ap.home
    return M.MAVLink_gps_global_origin_message(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                               int(round(h.alt_amsl_m * 1000)), int((now_s - ap.boot_s) * 1e6))


def build_battery_status(ap: Autopilot, now_s: float):
    """BATTERY_STATUS of a 4S pack."""
    cell = int(ap.battery.voltage_v / ap.battery.cells * 1000)
    volts = [cell] * ap.battery.cells + [65535] * (10 - ap.battery.cells)
    return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, volts,
                                            1000 if ap.armed else 100, -1, -1, int(ap.battery.remaining * 100))


def build_mission_current(ap: Autopilot, now_s: float):
    """MISSION_CURRENT with PX4's mission_state and mission_mode (px4-behaviour.md table)."""
    items = ap.missions[M.MAV_MISSION_TYPE_MISSION]
    if not items:
        return M.MAVLink_mission_current_message(0, 65535, 1, 2)
    running = ap.mode is FlightMode.MISSION
    state = 5 if ap.mission_finished else (3 if running else 2)
    seq = min(ap.mission_seq, len(items) - 1)
    return M.MAVLink_mission_current_message(seq, len(items), state, 1 if running else 2)


def build_vfr_hud(ap: Autopilot, now_s: float):
    """VFR_HUD: speeds, heading, throttle, altitude AMSL, climb."""
    k = ap.kin
    gs = math.hypot(k.vn_mps, k.ve_mps)
    return M.MAVLink_vfr_hud_message(gs, gs, int(math.degrees(k.yaw_rad) % 360), 50 if ap.armed else 0,
                                     ap.home.alt_amsl_m - k.d_m, -k.vd_mps)


STATUSTEXT_CHUNK = 50


def build_statustext_chunks(severity: int, text: str, text_id: int) -> list:
    """STATUSTEXT messages for one text: one with id 0 if it fits, else 50-byte chunks sharing ``text_id``."""
    raw = text.encode("utf-8", "replace")
    if len(raw) <= STATUSTEXT_CHUNK:
        return [M.MAVLink_statustext_message(severity, raw, 0, 0)]
    parts = [raw[i:i + STATUSTEXT_CHUNK] for i in range(0, len(raw), STATUSTEXT_CHUNK)]
    if len(parts[-1]) == STATUSTEXT_CHUNK:
        parts.append(b"")  # a full last chunk has no terminator: an empty one ends the text
    return [M.MAVLink_statustext_message(severity, p, text_id, i) for i, p in enumerate(parts)]


def build_autopilot_version(ap: Autopilot, now_s: float):
    """AUTOPILOT_VERSION with PX4's capability bits."""
    return M.MAVLink_autopilot_version_message(PX4_CAPABILITIES, PX4_FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                               [0] * 8, 0, 0, ap.system_id, [0] * 18)


BUILDERS = {
    M.MAVLINK_MSG_ID_HEARTBEAT: build_heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: build_sys_status,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: build_gps_raw_int,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: build_global_position_int,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: build_local_position_ned,
    M.MAVLINK_MSG_ID_ATTITUDE: build_attitude,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: build_extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: build_home_position,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: build_battery_status,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: build_mission_current,
    M.MAVLINK_MSG_ID_VFR_HUD: build_vfr_hud,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: build_autopilot_version,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: build_gps_global_origin,
}
#: Messages REQUEST_MESSAGE answers (PX4 refuses GPS_RAW_INT although it streams it).
REQUESTABLE = {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
               M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_BATTERY_STATUS}

#: Stream rates in Hz. PX4 streams position and attitude at ~50 Hz on the GCS link; 10 Hz here
#: keeps a hundred vehicles in real time (SET_MESSAGE_INTERVAL raises it).
GCS_STREAMS_HZ = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 1.0, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0, M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0, M.MAVLINK_MSG_ID_ATTITUDE: 10.0, M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5, M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
}
API_STREAMS_HZ = {**GCS_STREAMS_HZ, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 20.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0,
                  M.MAVLINK_MSG_ID_ATTITUDE: 20.0, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0, M.MAVLINK_MSG_ID_SYS_STATUS: 5.0}


@dataclass
class _Transfer:
    direction: str          # "up" (GCS uploads) or "down"
    mission_type: int
    count: int
    items: list = field(default_factory=list)
    expected: int = 0
    last_progress_s: float = 0.0
    last_request_s: float = 0.0


class VehicleLink(asyncio.DatagramProtocol):
    """One UDP link of a vehicle: its own socket, remote address, MAVLink parser, faults and streams."""

    def __init__(self, vehicle: "SimVehicle", name: str, remote: tuple[str, int], streams_hz: dict[int, float]):
        self.vehicle = vehicle
        self.name = name
        self.remote = remote
        self.faults = LinkFaults()
        self.counters = LinkCounters()
        self.transport: asyncio.DatagramTransport | None = None
        self.parser = new_parser(vehicle.ap.system_id, AUTOPILOT_COMPONENT_ID)
        self.intervals_s = {mid: 1.0 / hz for mid, hz in streams_hz.items()}
        self.next_due_s = {mid: 0.0 for mid in self.intervals_s}
        self.transfer: _Transfer | None = None
        self.last_command: tuple | None = None
        self.legacy_items = False
        self.last_upload: tuple[int, int] | None = None  # (mission type, count) of the last completed upload
        self.peer = (255, 190)  # system and component of whoever spoke last (acks go to them)

    # transport
    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        f = self.faults
        if f.cut or (f.loss and random.random() < f.loss):
            self.counters.dropped += 1
            return
        if f.delay_s:
            asyncio.get_running_loop().call_later(f.delay_s, self._receive, data, addr)
        else:
            self._receive(data, addr)

    def _receive(self, data: bytes, addr) -> None:
        self.remote = addr  # PX4 answers whoever talks to it
        msgs, bad = parse_datagram(self.parser, data)
        self.counters.bad_frames += bad
        for msg in msgs:
            self.counters.rx_packets += 1
            try:
                self.vehicle.handle(self, msg)
            except Exception as e:  # never let one message crash the vehicle
                self.counters.ignored += 1
                self.vehicle.ap.say(f"sim: ignored {msg.get_type()}: {type(e).__name__}", M.MAV_SEVERITY_WARNING)

    def send(self, msg) -> None:
        """Encode and send one message to the link's remote (subject to the faults)."""
        if self.transport is None:
            return
        buf = encode(self.parser, msg)
        f = self.faults
        if f.cut or (f.loss and random.random() < f.loss):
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
        for mid, interval in self.intervals_s.items():
            if interval > 0 and now_s >= self.next_due_s[mid]:
                self.next_due_s[mid] = max(self.next_due_s[mid] + interval, now_s)
                self.send(BUILDERS[mid](ap, now_s))


class SimVehicle:
    """A simulated PX4 vehicle: an autopilot behind a GCS link and an API link."""

    def __init__(self, ap: Autopilot, gcs_local: tuple[str, int], gcs_remote: tuple[str, int],
                 api_local: tuple[str, int] | None, api_remote: tuple[str, int] | None, clock) -> None:
        self.ap = ap
        self._text_id = 0  # STATUSTEXT.id of the last chunked text
        self.clock = clock
        self.local = {"gcs": gcs_local, "api": api_local}
        self.links: dict[str, VehicleLink] = {"gcs": VehicleLink(self, "gcs", gcs_remote, GCS_STREAMS_HZ)}
        if api_local is not None and api_remote is not None:
            self.links["api"] = VehicleLink(self, "api", api_remote, API_STREAMS_HZ)

    async def open(self) -> None:
        """Bind the links' sockets."""
        loop = asyncio.get_running_loop()
        for name, link in self.links.items():
            await loop.create_datagram_endpoint(lambda link=link: link, local_addr=self.local[name])

    def close(self) -> None:
        """Close the sockets."""
        for link in self.links.values():
            if link.transport is not None:
                link.transport.close()

    @property
    def bound_ports(self) -> dict[str, int]:
        """The UDP port each link listens on."""
        return {n: l.transport.get_extra_info("sockname")[1] for n, l in self.links.items() if l.transport}

    def tick(self, now_s: float, dt_s: float) -> None:
        """Physics, events, then streams."""
        ap = self.ap
        ap.tick(now_s, dt_s)
        self._send_texts()
        while ap.reached:
            self._broadcast(M.MAVLink_mission_item_reached_message(ap.reached.pop(0)))
        for link in self.links.values():
            link.stream(now_s)
            self._transfer_timers(link, now_s)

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
    def handle(self, link: VehicleLink, msg) -> None:
        """Dispatch one received message."""
        t = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.ap.system_id):
            link.counters.ignored += 1
            return
        now = self.clock()
        link.peer = (msg.get_srcSystem(), msg.get_srcComponent())
        fn = getattr(self, f"_on_{t.lower()}", None)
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
            if us < 0:
                link.intervals_s[mid] = 0.0
            elif us > 0:
                link.intervals_s[mid] = us / 1e6
            link.next_due_s.setdefault(mid, now)
            return [ACCEPTED]
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = _int(p[0], -1)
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
        elif name in self.ap.params:
            link.send(self._param_msg(name, names.index(name)))

    def _on_param_set(self, link, msg, now) -> None:
        name = self._param_name(msg.param_id)
        if name not in self.ap.params:
            return  # PX4: unknown name, no reply
        ptype = self.ap.params[name][1]
        value = param_float_to_value(msg.param_value, ptype)
        if not math.isfinite(float(value)):
            self.ap.say(f"param {name}: refused non-finite value", M.MAV_SEVERITY_WARNING)
            return
        self.ap.params[name] = (value, ptype)
        link.send(self._param_msg(name, sorted(self.ap.params).index(name)))

    # ----- missions --------------------------------------------------------------------------
    def _busy(self, link) -> bool:
        return any(l.transfer is not None for l in self.links.values())

    def _mission_ack(self, link, result: int, mission_type: int) -> None:
        link.send(M.MAVLink_mission_ack_message(*link.peer, result, mission_type))

    def _request_item(self, link, tr: _Transfer, now: float) -> None:
        tr.last_request_s = now
        if link.legacy_items:
            link.send(M.MAVLink_mission_request_message(*link.peer, tr.expected, tr.mission_type))
        else:
            link.send(M.MAVLink_mission_request_int_message(*link.peer, tr.expected, tr.mission_type))

    def _on_mission_count(self, link, msg, now) -> None:
        mtype = msg.mission_type
        if link.transfer is not None and link.transfer.direction == "up":
            self._mission_ack(link, M.MAV_MISSION_ERROR, mtype)  # new COUNT mid-upload
            link.transfer = None
            return
        if self._busy(link):
            self.ap.say("WPM: REJ. CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            self._mission_ack(link, M.MAV_MISSION_ERROR, mtype)
            return
        if msg.count == 0:
            self._commit(mtype, [])
            self._mission_ack(link, M.MAV_MISSION_ACCEPTED, mtype)
            return
        link.transfer = _Transfer("up", mtype, msg.count, last_progress_s=now)
        self._request_item(link, link.transfer, now)

    def _on_mission_item_int(self, link, msg, now) -> None:
        link.legacy_items = False
        self._item(link, msg, now, int(msg.x), int(msg.y))

    def _on_mission_item(self, link, msg, now) -> None:
        link.legacy_items = True
        self._item(link, msg, now, int(round(msg.x * 1e7)), int(round(msg.y * 1e7)))

    def _item(self, link, msg, now, x: int, y: int) -> None:
        tr = link.transfer
        if tr is None:
            last = link.last_upload
            if last is not None and last[0] == msg.mission_type and msg.seq == last[1] - 1:
                # PX4: the GCS missed the final ack and sent the last item again
                self._mission_ack(link, M.MAV_MISSION_ACCEPTED, msg.mission_type)
            else:
                self.ap.say("IGN MISSION_ITEM: No transfer", M.MAV_SEVERITY_CRITICAL)
                self._mission_ack(link, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        if tr.direction != "up" or msg.seq != tr.expected:
            return  # out of order: ignored, re-requested by the timer
        if msg.frame == M.MAV_FRAME_LOCAL_NED or (msg.command not in _KNOWN_ITEMS):
            self._mission_ack(link, M.MAV_MISSION_UNSUPPORTED if msg.command not in _KNOWN_ITEMS else M.MAV_MISSION_UNSUPPORTED_FRAME, tr.mission_type)
            link.transfer = None
            return
        tr.items.append(MissionItem(msg.seq, msg.frame, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4),
                                    x, y, msg.z, msg.autocontinue))
        tr.expected += 1
        tr.last_progress_s = now
        if tr.expected == tr.count:
            link.transfer = None
            link.last_upload = (tr.mission_type, tr.count)
            self._commit(tr.mission_type, tr.items)
            self._mission_ack(link, M.MAV_MISSION_ACCEPTED, tr.mission_type)
        else:
            self._request_item(link, tr, now)

    def _commit(self, mission_type: int, items: list) -> None:
        self.ap.missions[mission_type] = list(items)
        if mission_type == M.MAV_MISSION_TYPE_MISSION:
            self.ap.mission_id = (self.ap.mission_id + 1) & 0xFFFFFFFF
            self.ap.mission_seq, self.ap.mission_finished = 0, False

    def _on_mission_request_list(self, link, msg, now) -> None:
        if self._busy(link):
            self.ap.say("WPM: REJ. CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            self._mission_ack(link, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        items = self.ap.missions.get(msg.mission_type, [])
        link.send(M.MAVLink_mission_count_message(*link.peer, len(items), msg.mission_type))
        if items:
            link.transfer = _Transfer("down", msg.mission_type, len(items), list(items), last_progress_s=now)

    def _on_mission_request_int(self, link, msg, now) -> None:
        self._send_item(link, msg, now, legacy=False)

    def _on_mission_request(self, link, msg, now) -> None:
        self._send_item(link, msg, now, legacy=True)

    def _send_item(self, link, msg, now, legacy: bool) -> None:
        tr = link.transfer
        if tr is None or tr.direction != "down" or msg.seq >= tr.count or msg.seq > tr.expected:
            self.ap.say("WPM: REJ. CMD: Req. WP was unexpected", M.MAV_SEVERITY_CRITICAL)
            self._mission_ack(link, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        it = tr.items[msg.seq]
        tr.expected = max(tr.expected, msg.seq + 1)
        tr.last_progress_s = now
        cur = 1 if msg.seq == 0 else 0
        if legacy:
            link.send(M.MAVLink_mission_item_message(*link.peer, it.seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, it.command, cur,
                                                     it.autocontinue, *it.params, it.x / 1e7, it.y / 1e7, it.z,
                                                     tr.mission_type))
        else:
            link.send(M.MAVLink_mission_item_int_message(*link.peer, it.seq, it.frame, it.command, cur, it.autocontinue,
                                                         *it.params, it.x, it.y, it.z, tr.mission_type))

    def _on_mission_ack(self, link, msg, now) -> None:
        if link.transfer is not None and link.transfer.direction == "down":
            link.transfer = None

    def _on_mission_clear_all(self, link, msg, now) -> None:
        if self._busy(link):
            self.ap.say("WPM: IGN CLEAR CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            return
        self._commit(msg.mission_type, [])
        self._mission_ack(link, M.MAV_MISSION_ACCEPTED, msg.mission_type)

    def _on_mission_set_current(self, link, msg, now) -> None:
        if self._busy(link):
            self.ap.say("WPM: IGN WP CURR CMD: Busy", M.MAV_SEVERITY_CRITICAL)
            return
        items = self.ap.missions[M.MAV_MISSION_TYPE_MISSION]
        if msg.seq >= len(items):
            self.ap.say("WPM: WP CURR CMD: Not in list", M.MAV_SEVERITY_CRITICAL)
            return
        self.ap.mission_seq, self.ap.mission_finished = msg.seq, False
        link.send(build_mission_current(self.ap, now))

    def _transfer_timers(self, link: VehicleLink, now: float) -> None:
        tr = link.transfer
        if tr is None:
            return
        if now - tr.last_progress_s > TRANSFER_TIMEOUT_S:
            link.transfer = None
            self.ap.say("Operation timeout", M.MAV_SEVERITY_CRITICAL)
        elif tr.direction == "up" and now - tr.last_request_s >= RE_REQUEST_S:
            self._request_item(link, tr, now)


_KNOWN_ITEMS = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_DO_CHANGE_SPEED,
                M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_CMD_NAV_RALLY_POINT}
