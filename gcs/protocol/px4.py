"""PX4 protocol facts shared by the ground station and the simulator: modes, flags, type masks.

Numbers are PX4's (``px4_custom_mode.h``) and those measured on PX4 SITL
(``gcs/protocol/px4_behaviour.md``): custom_mode = main_mode << 16 | sub_mode << 24.
"""

from __future__ import annotations

from enum import Enum, IntEnum

from pymavlink.dialects.v20 import common as mavlink

MAVLINK = mavlink  # the dialect both sides encode and decode with

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190
AUTOPILOT_COMPONENT_ID = 1

#: PX4 SITL's UDP convention for instance i.
SITL_GCS_LOCAL_PORT_BASE = 18570   # vehicle listens here for the GCS link
SITL_GCS_REMOTE_PORT = 14550       # and sends the GCS link here
SITL_API_LOCAL_PORT_BASE = 14580   # vehicle listens here for the API (offboard) link
SITL_API_REMOTE_PORT_BASE = 14540  # and sends the API link here


class MainMode(IntEnum):
    """PX4 main modes."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class AutoSubMode(IntEnum):
    """PX4 AUTO sub-modes."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class FlightMode(Enum):
    """The PX4 flight modes a ground station asks for, as (main mode, sub-mode)."""

    POSITION = (MainMode.POSCTL, 0)
    ALTITUDE = (MainMode.ALTCTL, 0)
    MANUAL = (MainMode.MANUAL, 0)
    OFFBOARD = (MainMode.OFFBOARD, 0)
    HOLD = (MainMode.AUTO, AutoSubMode.LOITER)
    TAKEOFF = (MainMode.AUTO, AutoSubMode.TAKEOFF)
    MISSION = (MainMode.AUTO, AutoSubMode.MISSION)
    RETURN = (MainMode.AUTO, AutoSubMode.RTL)
    LAND = (MainMode.AUTO, AutoSubMode.LAND)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of this mode."""
        main, sub = self.value
        return (int(main) << 16) | (int(sub) << 24)

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> "FlightMode | None":
        """The mode of a HEARTBEAT.custom_mode, None for modes not listed."""
        return _BY_CUSTOM.get(int(custom_mode))

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> "FlightMode | None":
        """The mode of DO_SET_MODE's (param2 main mode, param3 sub-mode)."""
        if int(main) != MainMode.AUTO:
            sub = 0
        return _BY_CUSTOM.get((int(main) << 16) | (int(sub) << 24))


_BY_CUSTOM = {m.custom_mode: m for m in FlightMode}


class BaseMode(IntEnum):
    """HEARTBEAT.base_mode flags."""

    CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    AUTO = mavlink.MAV_MODE_FLAG_AUTO_ENABLED
    GUIDED = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    STABILIZE = mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    MANUAL_INPUT = mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def base_mode(mode: FlightMode, armed: bool) -> int:
    """HEARTBEAT.base_mode as PX4 sends it (measured: gcs/protocol/px4_behaviour.md)."""
    if mode is FlightMode.OFFBOARD:
        flags = BaseMode.CUSTOM | BaseMode.STABILIZE
    elif mode in (FlightMode.POSITION, FlightMode.ALTITUDE, FlightMode.MANUAL):
        flags = BaseMode.CUSTOM | BaseMode.STABILIZE | BaseMode.MANUAL_INPUT
    else:
        flags = BaseMode.CUSTOM | BaseMode.AUTO | BaseMode.GUIDED | BaseMode.STABILIZE
    return int(flags | (BaseMode.ARMED if armed else 0))


def is_armed(base_mode_flags: int) -> bool:
    """Armed flag of HEARTBEAT.base_mode."""
    return bool(base_mode_flags & BaseMode.ARMED)


class SystemStatus(IntEnum):
    """HEARTBEAT.system_status values PX4 uses."""

    UNINIT = mavlink.MAV_STATE_UNINIT          # pre-arm checks failing
    STANDBY = mavlink.MAV_STATE_STANDBY
    ACTIVE = mavlink.MAV_STATE_ACTIVE          # armed
    CRITICAL = mavlink.MAV_STATE_CRITICAL      # failsafe


class CommandResult(IntEnum):
    """COMMAND_ACK.result (MAV_RESULT); 9 is newer than pymavlink's generated dialect."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8
    UNSUPPORTED_MAV_FRAME = 9

    @classmethod
    def name_of(cls, result: int) -> str:
        """The result's name, or its number if unknown."""
        try:
            return cls(result).name
        except ValueError:
            return f"result {result}"


class LandedState(IntEnum):
    """EXTENDED_SYS_STATE.landed_state."""

    UNDEFINED = mavlink.MAV_LANDED_STATE_UNDEFINED
    ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
    LANDING = mavlink.MAV_LANDED_STATE_LANDING


class MissionState(IntEnum):
    """MISSION_CURRENT.mission_state (MAV_MISSION_STATE). PX4 reports NO_MISSION until its navigator has
    checked an uploaded mission and found it feasible (mavlink_mission.cpp update_mission_state: no items, or
    ``mission_result.valid`` false), and denies MISSION_START meanwhile ("Mission start denied! No valid
    mission", Commander.cpp); NOT_STARTED once it may be started."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5

    @classmethod
    def of(cls, value) -> "MissionState":
        """The state of a field value (UNKNOWN for one outside the enum, as an older dialect's 0)."""
        try:
            return cls(int(value))
        except (TypeError, ValueError):
            return cls.UNKNOWN


class TypeMask(IntEnum):
    """SET_POSITION_TARGET_* type masks: bits set mean "ignore"."""

    POSITION = 0x0FF8                # use x, y, z
    VELOCITY = 0x0FC7                # use vx, vy, vz
    POSITION_VELOCITY = 0x0FC0       # use both (velocity as feed-forward)
    IGNORE_POSITION = 0x0007
    IGNORE_VELOCITY = 0x0038
    IGNORE_ACCELERATION = 0x01C0
    IGNORE_YAW = 0x0400
    IGNORE_YAW_RATE = 0x0800


#: Mission item frames PX4 takes (GLOBAL, MISSION, GLOBAL_RELATIVE_ALT and their _INT forms); any
#: other, GLOBAL_TERRAIN_ALT (10) among them, is refused with MAV_MISSION_UNSUPPORTED_FRAME (measured).
PX4_MISSION_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_MISSION, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
})

#: AUTOPILOT_VERSION as PX4 SITL sends it.
PX4_CAPABILITIES = 59647
PX4_FLIGHT_SW_VERSION = 0x01110000

#: SYS_STATUS sensor bits a healthy PX4 reports present, enabled and healthy.
SENSORS_OK = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)

#: Parameters the simulator serves (name -> (value, MAV_PARAM_TYPE)); PX4 SITL's values.
PX4_PARAMS: dict[str, tuple[float, int]] = {
    "COM_DISARM_PRFLT": (10.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "COM_DISARM_LAND": (2.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "COM_OBL_RC_ACT": (0, mavlink.MAV_PARAM_TYPE_INT32),
    "COM_OF_LOSS_T": (1.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "COM_RC_IN_MODE": (1, mavlink.MAV_PARAM_TYPE_INT32),
    "GF_ACTION": (2, mavlink.MAV_PARAM_TYPE_INT32),
    "MIS_TAKEOFF_ALT": (2.5, mavlink.MAV_PARAM_TYPE_REAL32),
    "MIS_DIST_1WP": (10000.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_ACC_DOWN_MAX": (3.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_ACC_HOR": (3.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_ACC_HOR_MAX": (5.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_ACC_UP_MAX": (4.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_LAND_ALT1": (10.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_LAND_ALT2": (5.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_LAND_SPEED": (0.7, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_TKO_SPEED": (1.5, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_XY_CRUISE": (5.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_XY_VEL_MAX": (12.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_YAWRAUTO_MAX": (45.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_Z_VEL_MAX_DN": (1.5, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_Z_VEL_MAX_UP": (3.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "MPC_Z_V_AUTO_DN": (1.5, mavlink.MAV_PARAM_TYPE_REAL32),
    "NAV_ACC_RAD": (2.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "NAV_MC_ALT_RAD": (0.8, mavlink.MAV_PARAM_TYPE_REAL32),
    "NAV_RCL_ACT": (2, mavlink.MAV_PARAM_TYPE_INT32),
    "RTL_RETURN_ALT": (30.0, mavlink.MAV_PARAM_TYPE_REAL32),
    "SYS_AUTOSTART": (10040, mavlink.MAV_PARAM_TYPE_INT32),
}


#: The values the simulator accepts by PARAM_SET (inclusive): PX4's documented min and max where the
#: parameter reference gives them, else what keeps a vehicle physical. Real PX4 stores any value sent
#: over MAVLink (gcs/protocol/px4_behaviour.md; MPC_XY_CRUISE -1 measured), so the GCS checks what it reads too.
PX4_PARAM_RANGES: dict[str, tuple[float, float]] = {
    "COM_DISARM_PRFLT": (-1.0, 20.0), "COM_DISARM_LAND": (-1.0, 20.0), "COM_OBL_RC_ACT": (0, 7),
    "COM_OF_LOSS_T": (0.0, 60.0), "COM_RC_IN_MODE": (0, 4), "GF_ACTION": (0, 5), "MIS_TAKEOFF_ALT": (0.0, 1000.0),
    "MIS_DIST_1WP": (-1.0, 100000.0), "MPC_ACC_DOWN_MAX": (0.5, 15.0), "MPC_ACC_HOR": (0.5, 15.0),
    "MPC_ACC_HOR_MAX": (0.5, 15.0), "MPC_ACC_UP_MAX": (0.5, 15.0), "MPC_LAND_ALT1": (0.0, 122.0),
    "MPC_LAND_ALT2": (0.0, 122.0), "MPC_LAND_SPEED": (0.1, 10.0), "MPC_TKO_SPEED": (0.1, 10.0),
    "MPC_XY_CRUISE": (0.5, 20.0), "MPC_XY_VEL_MAX": (0.5, 20.0), "MPC_YAWRAUTO_MAX": (5.0, 360.0),
    "MPC_Z_VEL_MAX_DN": (0.1, 8.0), "MPC_Z_VEL_MAX_UP": (0.1, 8.0), "MPC_Z_V_AUTO_DN": (0.1, 8.0),
    "NAV_ACC_RAD": (0.05, 200.0), "NAV_MC_ALT_RAD": (0.05, 200.0), "NAV_RCL_ACT": (0, 6),
    "RTL_RETURN_ALT": (0.0, 1000.0), "SYS_AUTOSTART": (0, 9999999),
}


class OffboardLossAction(IntEnum):
    """COM_OBL_RC_ACT: what PX4 does when the offboard stream stops."""

    POSITION = 0
    ALTITUDE = 1
    MANUAL = 2
    RETURN = 3
    LAND = 4
    HOLD = 5
    TERMINATE = 6   # motors off: the vehicle falls
    DISARM = 7      # the same, by disarming


_INT_PARAM_TYPES = frozenset({
    mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_UINT32, mavlink.MAV_PARAM_TYPE_INT8,
    mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT16,
})


def param_value_to_float(value: float | int, param_type: int) -> float:
    """PARAM_VALUE.param_value for a value: INT32 travels bytewise in the float (as PX4 does)."""
    import struct

    if param_type in _INT_PARAM_TYPES:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def param_float_to_value(wire: float, param_type: int) -> float | int:
    """Inverse of :func:`param_value_to_float`."""
    import struct

    if param_type in _INT_PARAM_TYPES:
        return struct.unpack("<i", struct.pack("<f", float(wire)))[0]
    return float(wire)
