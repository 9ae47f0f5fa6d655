"""How a simulated PX4 vehicle comes down and says so: return (climb, fly home, descend), PX4's landing speed law,
and the landed state through take-off, landing (in LAND, RETURN or a mission's land item) and disarm."""

from __future__ import annotations

import math

from gcs.protocol.px4 import FlightMode, LandedState
from sim.kinematics import MotionTarget

#: Height over home at which a take-off is detected (m).
TAKEOFF_DETECT_M = 0.5


class LandingControl:
    """The landing part of :class:`sim.autopilot.Autopilot` (which supplies the state it reads)."""

    def _rtl_target(self) -> MotionTarget:
        cruise = self.param("MPC_XY_CRUISE")
        rtl_down = self.home_ned[2] - self.param("RTL_RETURN_ALT")
        hn, he = self.home_ned[0], self.home_ned[1]
        horiz = math.hypot(self.kin.n_m - hn, self.kin.e_m - he)
        if self._rtl_phase == 0:
            if self.kin.d_m <= rtl_down + 0.5 or horiz < self.param("NAV_ACC_RAD"):
                self._rtl_phase = 1
            return MotionTarget(position_ned_m=(self.kin.n_m, self.kin.e_m, min(self.kin.d_m, rtl_down)))
        if self._rtl_phase == 1:
            if horiz < 0.5:
                self._rtl_phase = 2
            return MotionTarget(position_ned_m=(hn, he, min(self.kin.d_m, rtl_down)), max_h_speed_mps=cruise)
        return self._descent_target(hn, he)

    def land_speed_mps(self) -> float:
        """PX4's landing descent: MPC_Z_V_AUTO_DN above MPC_LAND_ALT1 over the ground, MPC_LAND_SPEED
        below MPC_LAND_ALT2, blended between (FlightTaskAuto's landing speed)."""
        h = self.ground_down_m() - self.kin.d_m
        fast, slow = self.param("MPC_Z_V_AUTO_DN"), self.param("MPC_LAND_SPEED")
        alt1, alt2 = self.param("MPC_LAND_ALT1"), self.param("MPC_LAND_ALT2")
        if h <= alt2:
            return slow
        if h >= alt1:
            return fast
        return slow + (fast - slow) * (h - alt2) / (alt1 - alt2)

    def _descent_target(self, n_m: float, e_m: float) -> MotionTarget:
        # aim a metre below the ground under it: the step stops at contact, wherever the ground is
        v = self.land_speed_mps()
        return MotionTarget(position_ned_m=(n_m, e_m, self.ground_down_m() + 1.0), velocity_ned_mps=(0.0, 0.0, v),
                            max_down_mps=v)

    def _landing_logic(self, now_s: float) -> None:
        k = self.kin
        if not self.armed:
            self.landed_state = LandedState.ON_GROUND if k.on_ground else LandedState.IN_AIR
            return
        if k.on_ground:
            if self._took_off:
                if self._landed_at_s is None:
                    self._landed_at_s = now_s
                    self.landed_state = LandedState.ON_GROUND
                    self.say("Landing detected")
                    if self.mission_landing:
                        self.reached.append(self.mission_seq)
                        self.mission_landing, self.mission_finished = False, True
                        self._hold_ned = self.position_ned  # on the ground, where it stays until it disarms
                        self.say("Mission finished, landed")
                elif now_s - self._landed_at_s >= self.param("COM_DISARM_LAND"):
                    self._landed_at_s = None
                    self._disarm("landing")
                    if self.mode is not FlightMode.MISSION:  # PX4 stays in Mission after its mission's land item
                        self._set_mode(FlightMode.OFFBOARD if self.user_mode is FlightMode.OFFBOARD else FlightMode.HOLD)
            return
        self._landed_at_s = None
        if not self._took_off and self.home_ned[2] - k.d_m > TAKEOFF_DETECT_M:
            self._took_off = True
            self.landed_state = LandedState.TAKEOFF
            self.say("Takeoff detected")
        if self.mode is FlightMode.TAKEOFF and k.d_m <= self._takeoff_down_m + 0.3:
            self.landed_state = LandedState.IN_AIR
            self._set_mode(FlightMode.HOLD)
            self._hold_ned = (k.n_m, k.e_m, self._takeoff_down_m)
        elif (self.mode is FlightMode.LAND or (self.mode is FlightMode.RETURN and self._rtl_phase == 2)
              or (self.mode is FlightMode.MISSION and self.mission_landing)):
            self.landed_state = LandedState.LANDING
        elif self.landed_state is not LandedState.TAKEOFF or self.mode is not FlightMode.TAKEOFF:
            if self.landed_state is not LandedState.TAKEOFF or self.home_ned[2] - k.d_m > 2.0:
                self.landed_state = LandedState.IN_AIR
