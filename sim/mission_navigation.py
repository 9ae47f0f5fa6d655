"""How a simulated PX4 vehicle flies its mission: items in order, DO_CHANGE_SPEED at once, a waypoint
reached within its acceptance radius (at least NAV_ACC_RAD), take-off straight up, land at the item
(still in Mission mode),
RTL, and "Mission finished, loitering" after the last (PX4's navigator, as measured on SITL)."""

from __future__ import annotations

import math

from gcs.protocol.geo import ground_distance_m
from gcs.protocol.mission_item import MissionItem, first_position
from gcs.protocol.px4 import MAVLINK as M
from sim.geofence import fence_zones
from gcs.protocol.px4 import FlightMode
from sim.kinematics import MotionTarget


#: How long after an upload PX4's navigator has checked a new mission (simulated seconds; its loop runs at
#: tens of Hz, and the commander's mission flag follows at its own rate). On SITL B a one-item mission armed
#: 1.0 s after its upload (check, MISSION_CURRENT, MISSION_START, arming); on PX4 main of 2025-07 (SIH,
#: PX4_SIM_SPEED_FACTOR 4) MISSION_START sent every 20 ms from the upload's ACK on was DENIED twice and
#: ACCEPTED 0.05 s after the ACK (about 0.2 s of the vehicle's time; at factor 1 the first one, 0.01 s after).
#: Half a second here, longer than PX4's: a ground station switching to Mission straight after its verify is
#: refused, as it may be on PX4.
MISSION_CHECK_S = 0.5


class MissionNavigation:
    """The mission part of :class:`sim.autopilot.Autopilot` (which supplies the state it reads)."""

    def store_mission(self, mission_type: int, items: list[MissionItem]) -> None:
        """Keep an uploaded mission, fence or rally list; a new mission starts at its first item once
        PX4's feasibility check passes."""
        self.missions[mission_type] = list(items)
        if mission_type == M.MAV_MISSION_TYPE_FENCE:
            self.fence = fence_zones(items)
        if mission_type == M.MAV_MISSION_TYPE_MISSION:
            self.mission_id = (self.mission_id + 1) & 0xFFFFFFFF
            self.mission_seq, self.mission_finished = 0, False
            # PX4's navigator checks a new mission in its own loop, after the upload: until then MISSION_CURRENT
            # says NO_MISSION and MISSION_START is denied ("No valid mission"); tick() runs the check
            self.mission_valid, self.mission_check_due_s = False, -1.0

    def check_new_mission(self, now_s: float) -> None:
        """Run the feasibility check of a newly stored mission MISSION_CHECK_S after the upload (see store_mission)."""
        if self.mission_check_due_s is None:
            return
        if self.mission_check_due_s < 0:
            self.mission_check_due_s = now_s + MISSION_CHECK_S
        if now_s >= self.mission_check_due_s:
            self.mission_check_due_s = None
            self.mission_valid = self.mission_feasible(self.missions[M.MAV_MISSION_TYPE_MISSION])

    def mission_feasible(self, items: list[MissionItem]) -> bool:
        """PX4's feasibility check on a new mission (navigator FeasibilityChecker): not empty, and with
        MIS_DIST_1WP > 0 the first item with a position lies within it of where the vehicle is (PX4
        reads x, y = 0, 0 as latitude and longitude 0 here). A failed check says why and leaves the
        mission stored but not startable."""
        if not items:
            return False
        limit = self.param("MIS_DIST_1WP")
        first = first_position(items)
        if limit <= 0 or first is None:
            return True
        lat, lon, _ = self.frame.to_geodetic(self.position_ned)
        dist = ground_distance_m(lat, lon, first.x / 1e7, first.y / 1e7)
        if dist < limit:
            return True
        self.say(f"First waypoint too far away: {int(dist)}m, {int(limit)} max", M.MAV_SEVERITY_CRITICAL)
        return False

    def _item_ned(self, it: MissionItem) -> tuple[float, float, float]:
        if it.x == 0 and it.y == 0:
            lat, lon = self.frame.to_geodetic(self.position_ned)[:2]
        else:
            lat, lon = it.x / 1e7, it.y / 1e7
        relative = it.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        alt = self.home.alt_amsl_m + it.z if relative else it.z
        return tuple(float(v) for v in self.frame.from_geodetic((lat, lon, alt)))  # type: ignore[return-value]

    def _mission_target(self, now_s: float, cruise: float) -> MotionTarget:
        items = self.missions[M.MAV_MISSION_TYPE_MISSION]
        if self.mission_finished or self.mission_seq >= len(items):
            return MotionTarget(position_ned_m=self._hold_ned)
        it = items[self.mission_seq]
        while it.command == M.MAV_CMD_DO_CHANGE_SPEED:
            # a DO item acts at once and the mission goes on: ground speed p2 (-1: back to cruise)
            self.mission_speed_mps = float(it.params[1]) if it.params[1] > 0 else None
            if self.mission_seq + 1 >= len(items):
                self._advance_mission()
                return MotionTarget(position_ned_m=self._hold_ned)
            self.mission_seq += 1
            it = items[self.mission_seq]
        if self.mission_speed_mps is not None:
            cruise = self.mission_speed_mps
        if it.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._advance_mission()
            self._set_mode(FlightMode.RETURN)
            return self._rtl_target()
        if it.command == M.MAV_CMD_NAV_LAND:
            n, e, _ = self._item_ned(it)
            if not self.mission_landing and math.hypot(n - self.kin.n_m, e - self.kin.e_m) > 1.0:
                return MotionTarget(position_ned_m=(n, e, self.kin.d_m), max_h_speed_mps=cruise)
            # PX4 (SITL, 2025-07 main) lands its mission's NAV_LAND in Mission mode: the item stays current,
            # landed_state LANDING, and at touch-down it is reached ("Mission finished, landed")
            self.mission_landing = True
            return self._descent_target(n, e)
        target = self._item_ned(it)
        if it.command == M.MAV_CMD_NAV_TAKEOFF:
            target = (self.kin.n_m, self.kin.e_m, target[2]) if not self._took_off or self.kin.d_m > target[2] + 1 else target
        accept = max(self.param("NAV_ACC_RAD"), it.params[1] if it.command == M.MAV_CMD_NAV_WAYPOINT else 0.0)
        if it.command == M.MAV_CMD_NAV_TAKEOFF:  # PX4: a take-off is reached at its altitude (NAV_MC_ALT_RAD)
            reached = abs(target[2] - self.kin.d_m) <= self.param("NAV_MC_ALT_RAD")
        else:
            reached = math.dist(target, self.position_ned) <= accept
        if reached:
            self._advance_mission()
            if self.mission_finished:
                self._hold_ned = target  # PX4 loiters at the last setpoint when the mission ends there
        return MotionTarget(position_ned_m=target, max_h_speed_mps=cruise)

    def _advance_mission(self) -> None:
        items = self.missions[M.MAV_MISSION_TYPE_MISSION]
        self.reached.append(self.mission_seq)
        if self.mission_seq + 1 >= len(items):
            self.mission_finished = True
            self.say("Mission finished, loitering")
            self._set_mode(FlightMode.HOLD)
        else:
            self.mission_seq += 1

