"""What a simulated PX4 vehicle sends: small pure builders of its messages from the autopilot's state
(callable without a socket), which messages a request may ask for, and the stream rates."""

from __future__ import annotations

import math

from gcs.protocol.px4 import PX4_CAPABILITIES, PX4_FLIGHT_SW_VERSION, SENSORS_OK, FlightMode, base_mode
from gcs.protocol.px4 import MAVLINK as M
from sim.autopilot import Autopilot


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
                                                 int(round(lon * 1e7)), int(round(alt * 1000)), int(round((ap.home_ned[2] - k.d_m) * 1000)),
                                                 int(k.vn_mps * 100), int(k.ve_mps * 100), int(k.vd_mps * 100), hdg)


def build_gps_raw_int(ap: Autopilot, now_s: float):
    """GPS_RAW_INT: a 3-D fix with 12 satellites."""
    lat, lon, alt = _lla(ap)
    k = ap.kin
    return M.MAVLink_gps_raw_int_message(int((now_s - ap.boot_s) * 1e6), M.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
                                         int(round(lon * 1e7)), int(round(alt * 1000)), 70, 100,
                                         int(math.hypot(k.vn_mps, k.ve_mps) * 100), 65535, 12)


def build_local_position_ned(ap: Autopilot, now_s: float):
    """LOCAL_POSITION_NED about the EKF origin (GPS_GLOBAL_ORIGIN), as PX4."""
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
    """HOME_POSITION: the home, and where it lies in the local frame (about the EKF origin)."""
    h = ap.home
    n, e, d = ap.home_ned
    return M.MAVLink_home_position_message(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                           int(round(h.alt_amsl_m * 1000)), n, e, d, [1.0, 0.0, 0.0, 0.0],
                                           0.0, 0.0, 0.0, int((now_s - ap.boot_s) * 1e6))


def build_gps_global_origin(ap: Autopilot, now_s: float):
    """GPS_GLOBAL_ORIGIN: the EKF origin, the reference of LOCAL_POSITION_NED."""
    h = ap.origin
    return M.MAVLink_gps_global_origin_message(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                               int(round(h.alt_amsl_m * 1000)), int((now_s - ap.boot_s) * 1e6))


def build_battery_status(ap: Autopilot, now_s: float):
    """BATTERY_STATUS of a 4S pack."""
    cell = int(ap.battery.voltage_v / ap.battery.cells * 1000)
    volts = [cell] * ap.battery.cells + [65535] * (10 - ap.battery.cells)
    return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, volts,
                                            1000 if ap.armed else 100, -1, -1, int(ap.battery.remaining * 100))


def build_mission_current(ap: Autopilot, now_s: float):
    """MISSION_CURRENT with PX4's mission_state and mission_mode (gcs/protocol/px4_behaviour.md)."""
    items = ap.missions[M.MAV_MISSION_TYPE_MISSION]
    seq = min(ap.mission_seq, len(items) - 1) if items else 0
    if ap.faults.silent_mission_state:
        return M.MAVLink_mission_current_message(seq, len(items) or 65535, 0, 0)
    if not items:
        return M.MAVLink_mission_current_message(0, 65535, 1, 2)
    if not ap.mission_valid:  # PX4: NO_MISSION until the navigator has found it feasible
        return M.MAVLink_mission_current_message(0, len(items), 1, 2)
    running = ap.mode is FlightMode.MISSION
    state = 5 if ap.mission_finished else (3 if running else 2)
    return M.MAVLink_mission_current_message(seq, len(items), state, 1 if running else 2)


def build_vfr_hud(ap: Autopilot, now_s: float):
    """VFR_HUD: speeds, heading, throttle, altitude AMSL, climb."""
    k = ap.kin
    gs = math.hypot(k.vn_mps, k.ve_mps)
    return M.MAVLink_vfr_hud_message(gs, gs, int(math.degrees(k.yaw_rad) % 360), 50 if ap.armed else 0,
                                     ap.alt_amsl_m, -k.vd_mps)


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

#: The GCS link's streams at boot, Hz of the vehicle's time: PX4's "normal" MAVLink mode, which SITL's GCS link
#: (UDP 18570+i) runs (mavlink_main.cpp, configure_streams_to_default, PX4 main of 2025-07): LOCAL_POSITION_NED
#: at 1 Hz, GLOBAL_POSITION_INT 5, ATTITUDE 15, until a ground station asks otherwise (SET_MESSAGE_INTERVAL,
#: which the simulator honours as PX4 does). A ground station that reads positions must ask for them.
GCS_STREAMS_HZ = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0, M.MAVLINK_MSG_ID_SYS_STATUS: 1.0, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0, M.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0, M.MAVLINK_MSG_ID_ATTITUDE: 15.0, M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5, M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
}
#: The API link's (PX4's "onboard" mode: positions at 30-50 Hz, attitude at 100), at most 20 Hz here: the
#: physics ticks at 25 Hz of simulated time, and a hundred vehicles stay in real time.
API_STREAMS_HZ = {**GCS_STREAMS_HZ, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 20.0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20.0,
                  M.MAVLINK_MSG_ID_ATTITUDE: 20.0, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0, M.MAVLINK_MSG_ID_SYS_STATUS: 5.0}


