"""A PX4-like autopilot: arming, modes, takeoff, landing, return, offboard, missions, failsafes.

Pure logic driven by the caller's clock (``now_s``): no sockets. The MAVLink endpoint
(:mod:`sim.endpoint`) turns messages into these calls and this state into telemetry. Behaviour
follows what PX4 SITL answered (``gcs/protocol/px4_behaviour.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from gcs.protocol.geo import GeoPoint, NedFrame
from gcs.protocol.mission_item import MissionItem
from gcs.protocol.px4 import PX4_PARAMS, FlightMode, LandedState, OffboardLossAction, SystemStatus
from gcs.protocol.px4 import MAVLINK as M
from sim.geofence import FenceZone, GeofenceGuard
from sim.landing import LandingControl
from sim.mission_navigation import MissionNavigation
from sim.offboard_control import FailsafeCause, OffboardControl, OffboardSetpoint
from sim.kinematics import Battery, KinematicLimits, KinematicState, MotionTarget, step

ACCEPTED = M.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = M.MAV_RESULT_DENIED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
FAILED = M.MAV_RESULT_FAILED

FORCE_MAGIC = 21196
OFFBOARD_STREAM_RECENT_S = 0.5   # a setpoint this recent lets offboard start
SEVERITY_INFO = M.MAV_SEVERITY_INFO
SEVERITY_WARNING = M.MAV_SEVERITY_WARNING
SEVERITY_CRITICAL = M.MAV_SEVERITY_CRITICAL


#: Highest take-off or reposition the simulated vehicle accepts (metres from home's altitude).
MAX_TAKEOFF_M = 1000.0


def _int(value: float, default: int = 0) -> int:
    """A command parameter as an integer; NaN (unused, as MAVSDK sends) reads as ``default``."""
    return int(value) if math.isfinite(value) and abs(value) < 2**31 else default


@dataclass
class VehicleFaults:
    """Faults of the vehicle itself: ``deny_arm`` refuses every arming (ACK 1 with a reason, as PX4 does for
    a failed check); ``no_climb`` makes a take-off end as PX4's did on SITL in mission mode ("Takeoff
    detected", then "Landing detected" and "Disarmed by landing" within seconds); ``climb_mps`` caps its
    climb below what its parameters allow (a heavy or weak vehicle)."""

    deny_arm: bool = False
    no_climb: bool = False
    climb_mps: float = 0.0  #: the most it climbs, whatever it is told and its parameters say (0: no such fault)
    #: MISSION_CURRENT without its mission_state and mission_mode (0: unknown), as PX4 main of 2025-07 sends it
    #: (measured on SITL, gcs/protocol/px4_behaviour.md): a ground station cannot see when a new mission is checked
    silent_mission_state: bool = False


class Autopilot(MissionNavigation, OffboardControl, GeofenceGuard, LandingControl):
    """One simulated PX4 vehicle's flight logic and state."""

    def __init__(self, system_id: int, home: GeoPoint, now_s: float = 0.0, *, preflight_s: float = 3.0,
                 limits: KinematicLimits = KinematicLimits(), terrain=None, origin: GeoPoint | None = None) -> None:
        """``terrain(lat_deg, lon_deg) -> ground AMSL m`` gives the world a ground (flat at home if None).

        ``origin`` is the EKF origin (GPS_GLOBAL_ORIGIN): the local NED frame is about it, as PX4's
        LOCAL_POSITION_NED is, and home lies where it lies in that frame (PX4 measured: they differ).
        """
        self.system_id = system_id
        self.terrain = terrain
        self.home = home
        self.origin = origin if origin is not None else home
        self.frame = NedFrame(self.origin)
        self.home_ned = tuple(float(v) for v in self.frame.from_geodetic((home.lat_deg, home.lon_deg, home.alt_amsl_m)))
        self.boot_s = now_s
        self.preflight_s = preflight_s
        self.limits = limits
        self.params: dict[str, tuple[float, int]] = dict(PX4_PARAMS)
        self.kin = KinematicState(*self.home_ned)
        self.battery = Battery()
        self.armed = False
        self.mode = FlightMode.HOLD
        self.user_mode = FlightMode.HOLD  # the last mode a user asked for (PX4 returns to it after landing)
        self.landed_state = LandedState.ON_GROUND
        self.failsafe = False
        self.failsafe_cause: FailsafeCause | None = None
        self.texts: list[tuple[int, str]] = []
        self.missions: dict[int, list[MissionItem]] = {M.MAV_MISSION_TYPE_MISSION: [], M.MAV_MISSION_TYPE_FENCE: [],
                                                       M.MAV_MISSION_TYPE_RALLY: []}
        self.mission_id = 0
        self.fence: list[FenceZone] = []
        self.fence_breach: FenceZone | None = None  # the zone breached now (the action is taken once per breach)
        self.mission_seq = 0
        self.mission_finished = False
        self.mission_landing = False  # descending on the mission's NAV_LAND (PX4 stays in Mission meanwhile)
        self.mission_valid = False  # PX4's feasibility check on the stored mission passed
        self.mission_check_due_s: float | None = None  # when a new mission's check runs (-1: at the next tick)
        self.mission_speed_mps: float | None = None  # set by DO_CHANGE_SPEED items; None: MPC_XY_CRUISE
        self.reached: list[int] = []  # MISSION_ITEM_REACHED to send
        self.setpoint: OffboardSetpoint | None = None
        self._hold_ned: tuple[float, float, float] = self.home_ned
        self._takeoff_down_m = -self.param("MIS_TAKEOFF_ALT")
        self._armed_at_s: float | None = None
        self.faults = VehicleFaults()
        self._airframe: tuple | None = None  # (the parameters it was built from, KinematicLimits)
        self._landed_at_s: float | None = None
        self._took_off = False
        self._rtl_phase = 0
        self._reposition: tuple[float, float, float] | None = None

    # ----- helpers -------------------------------------------------------------------------
    def param(self, name: str) -> float:
        """A parameter's value."""
        return self.params[name][0]

    @property
    def armed_at_s(self) -> float | None:
        """When the vehicle armed (None while disarmed)."""
        return self._armed_at_s

    def say(self, text: str, severity: int = SEVERITY_INFO) -> None:
        """Queue a STATUSTEXT."""
        self.texts.append((severity, text))

    def ground_down_m(self) -> float:
        """NED down of the ground under the vehicle (the home's down on a flat world, as PX4's SIH)."""
        if self.terrain is None:
            return self.home_ned[2]
        lat, lon, _ = self.frame.to_geodetic(self.position_ned)
        return self.origin.alt_amsl_m - float(self.terrain(float(lat), float(lon)))

    def checks_pass(self, now_s: float) -> bool:
        """Pre-arm checks pass once the estimator has settled after boot."""
        return now_s - self.boot_s >= self.preflight_s

    def system_status(self, now_s: float) -> SystemStatus:
        """HEARTBEAT.system_status."""
        if self.failsafe and self.armed:
            return SystemStatus.CRITICAL
        if self.armed:
            return SystemStatus.ACTIVE
        return SystemStatus.STANDBY if self.checks_pass(now_s) else SystemStatus.UNINIT

    @property
    def alt_amsl_m(self) -> float:
        """The vehicle's altitude above mean sea level."""
        return self.origin.alt_amsl_m - self.kin.d_m

    @property
    def position_ned(self) -> tuple[float, float, float]:
        """NED metres about the EKF origin."""
        return (self.kin.n_m, self.kin.e_m, self.kin.d_m)

    def _set_mode(self, mode: FlightMode, user: bool = False) -> None:
        if mode is FlightMode.HOLD or mode is FlightMode.POSITION:
            self._hold_ned = self.position_ned
            self._reposition = None
        if mode is FlightMode.RETURN:
            self._rtl_phase = 0
        if mode is FlightMode.MISSION and self.mission_finished:
            self.mission_seq, self.mission_finished = 0, False
        if mode is not self.mode:
            self.mission_speed_mps = None  # a speed change lasts until the mode changes (MAVLink's DO_CHANGE_SPEED)
            self.mission_landing = False
        self.mode = mode
        if user:
            self.user_mode = mode
            self.failsafe = False

    def _arm(self, now_s: float, by: str) -> None:
        self.armed = True
        self._armed_at_s = now_s
        self._took_off = False
        self.say(f"Armed by {by}")
        if self.mode is FlightMode.HOLD:
            self._hold_ned = self.position_ned

    def _disarm(self, why: str) -> None:
        self.armed = False
        self._armed_at_s = None
        self.failsafe = False
        self.say(f"Disarmed by {why}")

    # ----- commands ------------------------------------------------------------------------
    def command(self, command: int, p: tuple[float, ...], now_s: float, frame: int | None = None) -> list[int]:
        """Execute a COMMAND_LONG / COMMAND_INT (``frame`` set); the COMMAND_ACK results to send."""
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return [self._cmd_arm(p, now_s)]
        if command == M.MAV_CMD_NAV_TAKEOFF:
            alt_amsl = p[6]
            rel = self.param("MIS_TAKEOFF_ALT") if math.isnan(alt_amsl) else alt_amsl - self.home.alt_amsl_m
            if not (math.isfinite(rel) and rel <= MAX_TAKEOFF_M):  # +inf: no endless climb
                self.say(f"Takeoff denied: altitude {alt_amsl} m", SEVERITY_CRITICAL)
                return [DENIED]
            if math.isnan(alt_amsl):
                self.say(f"Using default takeoff altitude: {rel:.2f} m")
            self._takeoff_down_m = self.home_ned[2] - max(1.0, rel)
            if self._takeoff_down_m > self.kin.d_m:  # PX4's takeoff.cpp: "let's not go down"
                self._takeoff_down_m = self.kin.d_m
                self.say("Already higher than takeoff altitude", SEVERITY_CRITICAL)
            self._hold_ned = (self.kin.n_m, self.kin.e_m, self._takeoff_down_m)
            self._set_mode(FlightMode.TAKEOFF, user=True)
            self._fail_takeoff()
            return [ACCEPTED]
        if command == M.MAV_CMD_NAV_LAND:
            if not self.armed:
                return [DENIED]
            self._set_mode(FlightMode.LAND, user=True)
            return [ACCEPTED]
        if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if not self.armed:
                return [DENIED]
            self._set_mode(FlightMode.RETURN, user=True)
            return [ACCEPTED]
        if command == M.MAV_CMD_DO_SET_MODE:
            return [ACCEPTED, self._cmd_set_mode(_int(p[1]), _int(p[2]), now_s)]
        if command == M.MAV_CMD_DO_REPOSITION:
            return [self._cmd_reposition(p, frame)]
        if command == M.MAV_CMD_MISSION_START:
            if not self.mission_valid:
                self.say("Mission start denied! No valid mission", SEVERITY_CRITICAL)
                return [DENIED]
            if not self.armed:
                if not self.checks_pass(now_s) or self.faults.deny_arm:
                    self._deny_arm_text()
                    return [TEMPORARILY_REJECTED]
                self._arm(now_s, "mission start")
            self.mission_seq, self.mission_finished = max(0, _int(p[0])), False
            self._set_mode(FlightMode.MISSION, user=True)
            self.say("Executing Mission")
            self._fail_takeoff()
            return [ACCEPTED]
        return [UNSUPPORTED]

    def _cmd_arm(self, p, now_s: float) -> int:
        force = p[1] == FORCE_MAGIC
        if p[0] >= 0.5:
            if self.armed:
                return ACCEPTED
            if (not self.checks_pass(now_s) or self.faults.deny_arm) and not force:
                self._deny_arm_text()
                return TEMPORARILY_REJECTED
            if self.mode is FlightMode.OFFBOARD and not self._stream_recent(now_s) and not force:
                self.say("Arming denied: offboard setpoints missing", SEVERITY_CRITICAL)
                return TEMPORARILY_REJECTED
            self._arm(now_s, "external command")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        if not self.kin.on_ground and not force:
            self.say("Disarming denied: not landed", SEVERITY_CRITICAL)
            return TEMPORARILY_REJECTED
        self._disarm("external command")
        return ACCEPTED

    def _deny_arm_text(self) -> None:
        self.say("Arming denied: Resolve system health failures first", SEVERITY_CRITICAL)

    def _fail_takeoff(self) -> None:
        """With the ``no_climb`` fault: the take-off is detected, and the vehicle stays on the ground."""
        if self.faults.no_climb and self.armed:
            self._took_off = True
            self.say("Takeoff detected")
            self._takeoff_down_m = self.kin.d_m
            self._hold_ned = (self.kin.n_m, self.kin.e_m, self.kin.d_m + 1.0)
            if self.mode is FlightMode.MISSION:
                self.mission_finished = True
                self._set_mode(FlightMode.HOLD)

    def _stream_recent(self, now_s: float) -> bool:
        return self.setpoint is not None and now_s - self.setpoint.time_s <= OFFBOARD_STREAM_RECENT_S

    def _cmd_set_mode(self, main: int, sub: int, now_s: float) -> int:
        mode = FlightMode.from_main_sub(main, sub)
        if mode is None:
            self.say("Unsupported main mode", SEVERITY_CRITICAL)
            return TEMPORARILY_REJECTED
        if mode is FlightMode.OFFBOARD and self.armed and not self._stream_recent(now_s):
            self.say("Switching to Offboard is currently not available", SEVERITY_CRITICAL)
            return TEMPORARILY_REJECTED
        if mode is FlightMode.MISSION and not self.mission_valid:
            self.say("Switching to Mission is currently not available", SEVERITY_CRITICAL)
            return TEMPORARILY_REJECTED
        if mode in (FlightMode.LAND, FlightMode.RETURN) and not self.armed:
            return TEMPORARILY_REJECTED
        if mode is FlightMode.TAKEOFF:
            self._takeoff_down_m = self.home_ned[2] - self.param("MIS_TAKEOFF_ALT")
            self._hold_ned = (self.kin.n_m, self.kin.e_m, self._takeoff_down_m)
        self._set_mode(mode, user=True)
        return ACCEPTED

    def _cmd_reposition(self, p, frame: int | None) -> int:
        if frame is not None and frame != M.MAV_FRAME_GLOBAL_INT:
            return M.MAV_RESULT_UNSUPPORTED_MAV_FRAME
        lat, lon = (p[4] / 1e7, p[5] / 1e7) if frame is not None else (p[4], p[5])
        if not all(map(math.isfinite, (lat, lon))) or abs(lat) > 90 or abs(lon) > 180:
            return DENIED
        if not self.armed or self.kin.on_ground:
            return ACCEPTED  # PX4: accepted, nothing happens on the ground
        alt = p[6] if math.isfinite(p[6]) else self.alt_amsl_m
        if abs(alt - self.home.alt_amsl_m) > MAX_TAKEOFF_M:
            return DENIED
        n, e, d = self.frame.from_geodetic((lat, lon, alt))
        self._set_mode(FlightMode.HOLD, user=True)
        self._reposition = (float(n), float(e), float(d))
        self._hold_ned = self._reposition
        return ACCEPTED

    def airframe_limits(self) -> KinematicLimits:
        """The airframe's limits as the vehicle's parameters set them now (PX4's position controller
        caps every mode's velocity at MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN and its accelerations at
        MPC_ACC_HOR, MPC_ACC_UP_MAX)."""
        p = self.param
        key = (p("MPC_XY_VEL_MAX"), min(p("MPC_Z_VEL_MAX_UP"), self.faults.climb_mps or float("inf")),
               p("MPC_Z_VEL_MAX_DN"), p("MPC_ACC_HOR"), p("MPC_ACC_UP_MAX"))
        if self._airframe is None or self._airframe[0] != key:  # a tick's cost: built only when they change
            h, up, down, h_acc, v_acc = key
            self._airframe = (key, replace(self.limits, max_h_speed_mps=h, max_up_mps=up, max_down_mps=down,
                                           max_h_acc_mps2=h_acc, max_v_acc_mps2=v_acc))
        return self._airframe[1]

    # ----- the clock -----------------------------------------------------------------------
    def tick(self, now_s: float, dt_s: float) -> None:
        """Advance the vehicle by ``dt_s`` to ``now_s``: mode logic, then kinematics."""
        self.check_new_mission(now_s)
        self._mode_logic(now_s)
        target = self._target(now_s)
        limits = self.airframe_limits()
        if not self.armed:
            target = MotionTarget(velocity_ned_mps=(0.0, 0.0, limits.max_down_mps))
        self.kin = step(self.kin, target, limits, dt_s, self.ground_down_m())
        self.battery = self.battery.drain(dt_s, self.armed)
        self._landing_logic(now_s)

    def _mode_logic(self, now_s: float) -> None:
        self.geofence_logic()
        if self.mode is FlightMode.OFFBOARD and self.armed and not self.failsafe:
            last = self.setpoint.time_s if self.setpoint else -math.inf
            if now_s - last > self.param("COM_OF_LOSS_T"):
                self._offboard_lost()
        if self.armed and not self._took_off and self.kin.on_ground and self._armed_at_s is not None:
            if self.mode not in (FlightMode.TAKEOFF, FlightMode.MISSION, FlightMode.OFFBOARD) and \
                    now_s - self._armed_at_s > self.param("COM_DISARM_PRFLT"):
                self._disarm("auto preflight disarming")

    def _offboard_lost(self) -> None:
        self.failsafe, self.failsafe_cause = True, FailsafeCause.OFFBOARD_LOSS
        self.say("Failsafe activated", SEVERITY_CRITICAL)
        action = int(self.param("COM_OBL_RC_ACT"))
        # Without RC (COM_RC_IN_MODE=1) PX4 cannot fly position, altitude or manual: it returns.
        if action in (OffboardLossAction.LAND,):
            self._set_mode(FlightMode.LAND)
        elif action == OffboardLossAction.HOLD:
            self._set_mode(FlightMode.HOLD)
        elif action in (OffboardLossAction.TERMINATE, OffboardLossAction.DISARM):
            self.say("Flight termination active" if action == OffboardLossAction.TERMINATE else "Disarming",
                     SEVERITY_CRITICAL)
            self._disarm("offboard loss failsafe")  # unpowered: it comes down at once (tick)
        else:
            self._set_mode(FlightMode.RETURN)
            self.say(f"RTL: start return at {self.alt_amsl_m:.0f} m")

    def _target(self, now_s: float) -> MotionTarget:
        m = self.mode
        cruise = self.param("MPC_XY_CRUISE")
        if m is FlightMode.TAKEOFF:
            return MotionTarget(position_ned_m=self._hold_ned, max_up_mps=self.param("MPC_TKO_SPEED"))
        if m is FlightMode.LAND:
            return self._descent_target(self.kin.n_m, self.kin.e_m)
        if m is FlightMode.RETURN:
            return self._rtl_target()
        if m is FlightMode.OFFBOARD and self.setpoint is not None:
            sp = self.setpoint
            return MotionTarget(sp.position_ned_m, sp.velocity_ned_mps, sp.yaw_rad)
        if m is FlightMode.MISSION:
            return self._mission_target(now_s, cruise)
        return MotionTarget(position_ned_m=self._hold_ned, max_h_speed_mps=cruise)
