"""How a simulated PX4 vehicle takes offboard setpoints: SET_POSITION_TARGET_LOCAL_NED, and
SET_POSITION_TARGET_GLOBAL_INT in frames 5 and 6 only (PX4 refuses frame 3 with a text for every
message); invalid or non-finite setpoints are refused and count as no stream; a stream resumed during
the offboard-loss failsafe takes the vehicle back to offboard (measured on SITL)."""

from __future__ import annotations

import math
from enum import Enum
from dataclasses import dataclass

from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import FlightMode, TypeMask

SEVERITY_WARNING = M.MAV_SEVERITY_WARNING


class FailsafeCause(Enum):
    """Why a vehicle is in failsafe: setpoints coming back end an offboard-loss failsafe (measured on SITL),
    never a geofence one."""

    OFFBOARD_LOSS = "offboard loss"
    GEOFENCE = "geofence"


@dataclass
class OffboardSetpoint:
    """The latest valid offboard setpoint in the vehicle's NED frame."""

    position_ned_m: tuple[float, float, float] | None
    velocity_ned_mps: tuple[float, float, float] | None
    yaw_rad: float | None
    time_s: float


class OffboardControl:
    """The offboard part of :class:`sim.autopilot.Autopilot` (which supplies the state it reads)."""

    def offboard_local(self, type_mask: int, pos, vel, yaw: float, now_s: float) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED (NED frame); False when the setpoint is refused."""
        use_pos = not (type_mask & TypeMask.IGNORE_POSITION)
        use_vel = not (type_mask & TypeMask.IGNORE_VELOCITY)
        values = (list(pos) if use_pos else []) + (list(vel) if use_vel else [])
        if not (use_pos or use_vel) or not all(math.isfinite(v) and abs(v) < 1e6 for v in values):
            return False
        y = None if (type_mask & TypeMask.IGNORE_YAW) or not math.isfinite(yaw) else float(yaw)
        self.setpoint = OffboardSetpoint(tuple(map(float, pos)) if use_pos else None,
                                         tuple(map(float, vel)) if use_vel else None, y, now_s)
        resumable = self.failsafe and self.failsafe_cause is FailsafeCause.OFFBOARD_LOSS
        if resumable and self.user_mode is FlightMode.OFFBOARD and self.armed:
            self.failsafe = False
            self._set_mode(FlightMode.OFFBOARD)
        return True

    def offboard_global(self, frame: int, type_mask: int, lat_e7: int, lon_e7: int, alt_m: float, vel, yaw: float,
                        now_s: float) -> bool:
        """SET_POSITION_TARGET_GLOBAL_INT, frames 5 (AMSL) and 6 (above home, PX4's sign quirk kept out)."""
        if frame not in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            self.say(f"SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame {frame}", SEVERITY_WARNING)
            return False
        if type_mask & TypeMask.IGNORE_POSITION:
            return self.offboard_local(type_mask, (0.0, 0.0, 0.0), vel, yaw, now_s)
        lat, lon = lat_e7 / 1e7, lon_e7 / 1e7
        if not (math.isfinite(alt_m) and abs(alt_m) < 1e5 and abs(lat) <= 90 and abs(lon) <= 180):
            return False
        alt_amsl = alt_m if frame == M.MAV_FRAME_GLOBAL_INT else self.home.alt_amsl_m + alt_m
        ned = self.frame.from_geodetic((lat, lon, alt_amsl))
        return self.offboard_local(type_mask, tuple(float(v) for v in ned), vel, yaw, now_s)
