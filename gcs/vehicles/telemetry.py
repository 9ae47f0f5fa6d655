"""Telemetry state of one vehicle, rebuilt from MAVLink messages (live or replayed), pure.

Every value carries the time it was last updated (``*_t_s``), so its age can be told.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink import mavutil

from gcs.protocol.geo import GeoPoint
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import FlightMode, LandedState, MissionState, is_armed


#: Farther than this from its origin, a local position is not a vehicle's (PX4's local frame spans kilometres).
MAX_LOCAL_M = 1.0e6
#: Beyond this speed (m/s) a LOCAL_POSITION_NED is junk, as beyond MAX_LOCAL_M.
MAX_LOCAL_MPS = 300.0
#: Kept at most: the latest texts and mode changes (a vehicle spamming them cannot grow the ground
#: station's memory without bound), and texts still being reassembled from chunks.
MAX_TEXTS, MAX_MODE_CHANGES, MAX_PENDING_TEXTS = 1000, 10000, 8
#: The position period is smoothed over about 1 / PERIOD_SMOOTHING messages; gaps of MAX_PERIOD_S or more
#: (seconds) are outages, not the rate.
PERIOD_SMOOTHING, MAX_PERIOD_S = 0.05, 5.0


def printable(text: str) -> str:
    """``text`` with every control character escaped (``\\x1b``), so a vehicle's STATUSTEXT cannot clear
    the operator's screen or retitle the window."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


def _keep_last(items: list, n: int) -> None:
    if len(items) > n:
        del items[: len(items) - n]


def _geo_or_none(lat_e7: int, lon_e7: int, alt_mm: int) -> GeoPoint | None:
    """A geodetic point from MAVLink's integers, None when it is no place on Earth (|lat| > 90, |lon| > 180,
    or the INT32_MAX PX4 sends for "unknown")."""
    lat, lon = lat_e7 / 1e7, lon_e7 / 1e7
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        return None
    return GeoPoint(lat, lon, alt_mm / 1000)


def is_vehicle_heartbeat(msg) -> bool:
    """A HEARTBEAT from a vehicle, not from a ground station or another non-autopilot."""
    return msg.get_type() == "HEARTBEAT" and msg.type != M.MAV_TYPE_GCS and msg.autopilot != M.MAV_AUTOPILOT_INVALID


@dataclass(frozen=True)
class ModeChange:
    """A change of mode or arming seen in HEARTBEATs."""

    t_s: float
    armed: bool
    custom_mode: int
    mode: FlightMode | None
    name: str = ""  #: the mode as its own autopilot names it (PX4's or ArduPilot's scheme, by pymavlink)


@dataclass
class VehicleTelemetry:
    """What the ground station knows of one vehicle (system id), with the time of each value."""

    system_id: int
    autopilot: int | None = None
    vehicle_type: int | None = None        # HEARTBEAT.type (MAV_TYPE)
    heartbeat_t_s: float | None = None
    armed: bool = False
    custom_mode: int | None = None
    base_mode: int | None = None
    system_status: int | None = None
    position: GeoPoint | None = None
    alt_rel_m: float | None = None
    position_t_s: float | None = None
    first_position_t_s: float | None = None  # when the first valid position came (link clock)
    positions_heard: int = 0                 # valid GLOBAL_POSITION_INTs heard
    position_period_s: float | None = None  # smoothed interval between GLOBAL_POSITION_INTs (the link's rate)
    velocity_ned_mps: tuple[float, float, float] | None = None
    local_ned_m: tuple[float, float, float] | None = None
    local_velocity_ned_mps: tuple[float, float, float] | None = None  # with local_ned_m (LOCAL_POSITION_NED)
    local_t_s: float | None = None
    local_boot_s: float | None = None      # the vehicle's clock when it measured that local position
    attitude_rpy_rad: tuple[float, float, float] | None = None
    attitude_t_s: float | None = None
    landed_state: LandedState | None = None
    battery_remaining: float | None = None
    battery_voltage_v: float | None = None
    battery_t_s: float | None = None
    sensors_present: int | None = None    # SYS_STATUS bit fields (MAV_SYS_STATUS_SENSOR)
    sensors_health: int | None = None
    home: GeoPoint | None = None
    home_t_s: float | None = None
    ekf_origin: GeoPoint | None = None
    gps_fix: int | None = None
    gps_satellites: int | None = None
    mission_seq: int | None = None        # MISSION_CURRENT: the item flown now
    mission_state: "MissionState | None" = None  # MISSION_CURRENT: NO_MISSION until PX4 has checked a new one
    mission_total: int | None = None
    boot_s: float | None = None            # the vehicle's own clock (time_boot_ms) in its latest timed message
    boot_t_s: float | None = None          # when that message arrived (the ground station's clock)
    heartbeat_boot_s: float | None = None  # the vehicle's clock (boot_s) when its last HEARTBEAT came
    statustexts: list[tuple[float, int, str]] = field(default_factory=list)
    mode_changes: list[ModeChange] = field(default_factory=list)
    messages: int = 0
    texts_received: int = 0                # whole STATUSTEXTs so far (``statustexts`` keeps the last MAX_TEXTS)
    rejected: int = 0                      # messages whose values were no place or state a vehicle can have
    _text_chunks: dict[int, dict[int, str]] = field(default_factory=dict, repr=False)

    @property
    def mode(self) -> FlightMode | None:
        """The PX4 flight mode (None for another autopilot's modes or before the first HEARTBEAT)."""
        if self.custom_mode is None or self.autopilot != M.MAV_AUTOPILOT_PX4:
            return None
        return FlightMode.from_custom_mode(self.custom_mode)

    @property
    def local_origin(self) -> GeoPoint | None:
        """The origin of the vehicle's LOCAL_POSITION_NED frame: its EKF origin (GPS_GLOBAL_ORIGIN), None
        until reported. Never home: PX4's home differs from it (measured), and PX4 sends the origin
        once at boot, so a ground station that connects later asks for it (:func:`commands.wait_ready`)."""
        return self.ekf_origin

    @property
    def prearm_ok(self) -> bool | None:
        """SYS_STATUS's pre-arm check bit (PX4: "checks pass"); None when the vehicle does not report it."""
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        if self.sensors_present is None or not self.sensors_present & bit:
            return None
        return bool(self.sensors_health & bit)

    def unhealthy_sensors(self) -> list[str]:
        """Names of the sensors SYS_STATUS reports present but not healthy."""
        if self.sensors_present is None:
            return []
        bad = self.sensors_present & ~self.sensors_health
        return [e.name.removeprefix("MAV_SYS_STATUS_") for v, e in M.enums["MAV_SYS_STATUS_SENSOR"].items()
                if v & bad and (v & (v - 1)) == 0 and not e.name.endswith("ENUM_END")]

    def age_s(self, field_t_s: float | None, now_s: float) -> float:
        """Age of a value whose update time is ``field_t_s`` (inf if never set)."""
        return float("inf") if field_t_s is None else now_s - field_t_s

    def update(self, msg, t_s: float) -> None:
        """Fold one message from this vehicle into the state."""
        self.messages += 1
        kind = msg.get_type()
        if kind == "MISSION_CURRENT":
            self.mission_seq = int(msg.seq)
            self.mission_total = int(getattr(msg, "total", 0)) or None
            self.mission_state = MissionState.of(getattr(msg, "mission_state", 0))
        elif kind == "HEARTBEAT":
            if not is_vehicle_heartbeat(msg):
                return
            armed = is_armed(msg.base_mode)
            if armed != self.armed or msg.custom_mode != self.custom_mode or not self.mode_changes:
                self.autopilot = msg.autopilot
                mode = FlightMode.from_custom_mode(msg.custom_mode) if msg.autopilot == M.MAV_AUTOPILOT_PX4 else None
                self.mode_changes.append(ModeChange(t_s, armed, msg.custom_mode, mode, _mode_name(msg)))
                _keep_last(self.mode_changes, MAX_MODE_CHANGES)
            self.autopilot, self.armed, self.vehicle_type = msg.autopilot, armed, msg.type
            self.custom_mode, self.base_mode, self.system_status = msg.custom_mode, msg.base_mode, msg.system_status
            self.heartbeat_t_s = t_s
            self.heartbeat_boot_s = self.boot_s
        elif kind == "GLOBAL_POSITION_INT":
            position = _geo_or_none(msg.lat, msg.lon, msg.alt)
            if position is None:
                self.rejected += 1
                return
            self.position = position
            self._boot(msg.time_boot_ms, t_s)
            self.alt_rel_m = msg.relative_alt / 1000
            self.velocity_ned_mps = (msg.vx / 100, msg.vy / 100, msg.vz / 100)
            self._position_period(t_s)
            self.position_t_s = t_s
            if self.first_position_t_s is None:
                self.first_position_t_s = t_s
            self.positions_heard += 1
        elif kind == "LOCAL_POSITION_NED":
            if not (all(math.isfinite(v) and abs(v) < MAX_LOCAL_M for v in (msg.x, msg.y, msg.z))
                    and all(math.isfinite(v) and abs(v) < MAX_LOCAL_MPS for v in (msg.vx, msg.vy, msg.vz))):
                self.rejected += 1  # a position no vehicle can have: dropped, counted, never flown against
                return
            self.local_ned_m = (msg.x, msg.y, msg.z)
            self.local_velocity_ned_mps = (msg.vx, msg.vy, msg.vz)
            self.local_t_s = t_s
            self.local_boot_s = msg.time_boot_ms / 1000.0
            self._boot(msg.time_boot_ms, t_s)
        elif kind == "ATTITUDE":
            self.attitude_rpy_rad = (msg.roll, msg.pitch, msg.yaw)
            self.attitude_t_s = t_s
            self._boot(msg.time_boot_ms, t_s)
        elif kind == "EXTENDED_SYS_STATE":
            try:
                self.landed_state = LandedState(msg.landed_state)
            except ValueError:
                self.landed_state = LandedState.UNDEFINED
        elif kind == "SYS_STATUS":
            self.sensors_present, self.sensors_health = msg.onboard_control_sensors_present, msg.onboard_control_sensors_health
            if msg.battery_remaining >= 0:
                self.battery_remaining = msg.battery_remaining / 100
            self.battery_voltage_v = msg.voltage_battery / 1000
            self.battery_t_s = t_s
        elif kind == "HOME_POSITION":
            home = _geo_or_none(msg.latitude, msg.longitude, msg.altitude)
            if home is None:
                self.rejected += 1
                return
            self.home, self.home_t_s = home, t_s
        elif kind == "GPS_GLOBAL_ORIGIN":
            origin = _geo_or_none(msg.latitude, msg.longitude, msg.altitude)
            if origin is None:
                self.rejected += 1
                return
            self.ekf_origin = origin
        elif kind == "GPS_RAW_INT":
            self.gps_fix, self.gps_satellites = msg.fix_type, msg.satellites_visible
        elif kind == "STATUSTEXT":
            self._statustext(msg, t_s)

    def _position_period(self, t_s: float) -> None:
        gap = t_s - self.position_t_s if self.position_t_s is not None else None
        if gap is not None and 0.0 < gap < MAX_PERIOD_S:  # a gap of a lost link is not the link's rate
            p = self.position_period_s
            self.position_period_s = gap if p is None else p + PERIOD_SMOOTHING * (gap - p)

    def _boot(self, time_boot_ms: int, t_s: float) -> None:
        self.boot_s, self.boot_t_s = time_boot_ms / 1000.0, t_s

    def _statustext(self, msg, t_s: float) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "ignore")
        text = text.rstrip("\x00")
        text_id = getattr(msg, "id", 0)  # MAVLink 1 (ArduPilot) has neither id nor chunk_seq
        if text_id:  # a long text in 50-byte chunks sharing an id; a chunk shorter than 50 ends it
            parts = self._text_chunks.setdefault(text_id, {})
            parts[getattr(msg, "chunk_seq", 0)] = text
            if len(text.encode("utf-8")) >= 50:
                while len(self._text_chunks) > MAX_PENDING_TEXTS:
                    del self._text_chunks[next(iter(self._text_chunks))]
                return
            del self._text_chunks[text_id]
            text = "".join(parts[k] for k in sorted(parts))
        self.statustexts.append((t_s, msg.severity, printable(text)))
        self.texts_received += 1
        _keep_last(self.statustexts, MAX_TEXTS)


def _mode_name(msg) -> str:
    try:
        return mavutil.mode_string_v10(msg)
    except Exception:  # a hostile or unknown heartbeat: the number is still a name
        return f"Mode({msg.custom_mode})"


class FleetTelemetry:
    """Telemetry of every vehicle heard on a link, demultiplexed by system id."""

    def __init__(self) -> None:
        self.vehicles: dict[int, VehicleTelemetry] = {}
        self.bad_frames = 0

    def update(self, msg, t_s: float) -> VehicleTelemetry | None:
        """Fold one message; returns the vehicle it belonged to (None for GCS traffic and bad data)."""
        if msg.get_type() == "BAD_DATA":
            self.bad_frames += 1
            return None
        sysid = msg.get_srcSystem()
        if msg.get_type() == "HEARTBEAT" and not is_vehicle_heartbeat(msg):
            return None
        if sysid not in self.vehicles:
            if msg.get_type() != "HEARTBEAT":
                return None  # a vehicle is known from its first heartbeat
            self.vehicles[sysid] = VehicleTelemetry(sysid)
        v = self.vehicles[sysid]
        v.update(msg, t_s)
        return v
