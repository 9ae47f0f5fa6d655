"""The simulated autopilot without sockets: mission speeds (DO_CHANGE_SPEED) and PX4's landing descent."""

import math

import pytest

from gcs.protocol.geo import GeoPoint, NedFrame
from gcs.vehicles.mission import waypoint_mission
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import FlightMode
from sim.autopilot import Autopilot

HOME = GeoPoint(47.38, 8.52, 100.0)
DT = 0.05


def _airborne(alt_rel_m: float) -> tuple[Autopilot, float]:
    ap = Autopilot(1, HOME, 0.0, preflight_s=0.0)
    now = 0.1
    assert ap.command(M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0), now) == [0]
    ap.command(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, HOME.alt_amsl_m + alt_rel_m), now)
    while -ap.kin.d_m < alt_rel_m - 0.3:
        now += DT
        ap.tick(now, DT)
        assert now < 600
    return ap, now


def _fly_mission(speeds):
    ap, now = _airborne(20.0)
    frame = NedFrame(HOME)
    pts = [GeoPoint(*frame.to_geodetic((n, 0.0, -20.0))) for n in (0.0, 100.0, 200.0)]
    ap.store_mission(M.MAV_MISSION_TYPE_MISSION, waypoint_mission(pts, land=False, leg_speeds_mps=speeds))
    while not ap.mission_valid:  # PX4's navigator checks it first
        now += DT
        ap.tick(now, DT)
    ap.command(M.MAV_CMD_MISSION_START, (0, 0, 0, 0, 0, 0, 0), now)
    top = {1: 0.0, 2: 0.0}
    while not ap.mission_finished:
        now += DT
        ap.tick(now, DT)
        leg = 1 if ap.kin.n_m < 100.0 else 2
        if 10 < ap.kin.n_m % 100 < 90:  # the middle of each leg
            top[leg] = max(top[leg], math.hypot(ap.kin.vn_mps, ap.kin.ve_mps))
        assert now < 900
    return top


def test_do_change_speed_sets_each_legs_speed():
    top = _fly_mission([2.0, 4.0])
    assert abs(top[1] - 2.0) < 0.1 and abs(top[2] - 4.0) < 0.1
    plain = _fly_mission(None)
    assert abs(plain[1] - 5.0) < 0.1  # MPC_XY_CRUISE without a speed change


def test_land_descends_fast_high_and_slowly_near_the_ground():
    ap, now = _airborne(60.0)
    ap.command(M.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan), now)
    rates = {}
    while ap.mode is FlightMode.LAND and ap.armed and not ap.kin.on_ground:
        now += DT
        ap.tick(now, DT)
        rates.setdefault(round(-ap.kin.d_m), ap.kin.vd_mps)
        assert now < 600
    assert abs(rates[40] - ap.param("MPC_Z_V_AUTO_DN")) < 0.05  # above MPC_LAND_ALT1
    assert abs(rates[3] - ap.param("MPC_LAND_SPEED")) < 0.05    # below MPC_LAND_ALT2
    assert ap.param("MPC_LAND_SPEED") < rates[7] < ap.param("MPC_Z_V_AUTO_DN")


def test_offboard_loss_with_terminate_or_disarm_drops_the_vehicle():
    from gcs.protocol.px4 import OffboardLossAction

    for action in (OffboardLossAction.TERMINATE, OffboardLossAction.DISARM):
        ap, now = _airborne(20.0)
        ap.params["COM_OBL_RC_ACT"] = (int(action), ap.params["COM_OBL_RC_ACT"][1])
        ap.mode, ap.user_mode = FlightMode.OFFBOARD, FlightMode.OFFBOARD  # in offboard, and no setpoint comes
        for _ in range(100):
            now += DT
            ap.tick(now, DT)
        assert not ap.armed and ap.kin.vd_mps > 0  # unpowered: coming down, as PX4's termination does


@pytest.mark.parametrize("action, mode", [(0, FlightMode.RETURN), (1, FlightMode.RETURN), (2, FlightMode.RETURN),
                                          (3, FlightMode.RETURN), (4, FlightMode.LAND), (5, FlightMode.HOLD)])
def test_each_offboard_loss_action_without_rc(action, mode):
    """COM_OBL_RC_ACT 0-5 with no RC (COM_RC_IN_MODE 1, as SITL): position, altitude and manual need sticks,
    so PX4 returns; 3 returns, 4 lands, 5 holds; each once, as a failsafe, still armed and flying."""
    ap, now = _airborne(20.0)
    ap.params["COM_OBL_RC_ACT"] = (action, ap.params["COM_OBL_RC_ACT"][1])
    ap.mode, ap.user_mode = FlightMode.OFFBOARD, FlightMode.OFFBOARD
    for _ in range(int(2.0 / DT)):
        now += DT
        ap.tick(now, DT)
    assert ap.mode is mode and ap.failsafe and ap.armed
    assert (M.MAV_SEVERITY_CRITICAL, "Failsafe activated") in ap.texts


def test_a_simulators_params_are_set_on_every_vehicle_at_boot_and_checked():
    from sim.server import SimConfig, Simulator
    from tests.sim.conftest import sim_config

    base = sim_config(n=2, api=False)
    sim = Simulator(SimConfig(base.homes, base.ports, params=(("MPC_Z_V_AUTO_DN", 3.0),)))
    assert [v.ap.param("MPC_Z_V_AUTO_DN") for v in sim.vehicles] == [3.0, 3.0]
    with pytest.raises(ValueError, match="MPC_Z_V_AUTO_DN must be a number from"):
        Simulator(SimConfig(base.homes, base.ports, params=(("MPC_Z_V_AUTO_DN", -1.0),)))


@pytest.mark.parametrize("alt_amsl_m", [-1e30, HOME.alt_amsl_m + 2.0, math.nan])
def test_a_take_off_below_where_the_vehicle_flies_keeps_its_height(alt_amsl_m):
    """PX4's navigator (takeoff.cpp) never goes down for a take-off: a NAV_TAKEOFF in flight to -1e30 m, to
    2 m over home or to MIS_TAKEOFF_ALT (NaN) holds where it is, with "Already higher than takeoff altitude"
    (the simulator once dropped the vehicle from 18 m to 1.6 m)."""
    ap, now = _airborne(18.0)
    assert ap.command(M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, alt_amsl_m), now) == [0]
    for _ in range(int(10.0 / DT)):
        now += DT
        ap.tick(now, DT)
        assert -ap.kin.d_m > 17.0
    assert any("Already higher than takeoff altitude" in t for t in ap.texts)


def test_a_missions_land_item_is_flown_in_mission_mode_to_the_ground_and_the_vehicle_stays_in_mission():
    """As PX4 (main of 2025-07, SIH, measured): take-off, waypoint, NAV_LAND: during the descent the mode stays
    Mission, the land item stays current and landed_state is LANDING; at touch-down the item is reached
    ("Mission finished, landed"), the vehicle disarms and keeps Mission as its mode."""
    from gcs.protocol.px4 import LandedState
    from sim.messages import build_mission_current

    ap, now = _airborne(10.0)
    frame = NedFrame(HOME)
    pts = [GeoPoint(*frame.to_geodetic((n, 0.0, -10.0))) for n in (0.0, 20.0)]
    items = waypoint_mission(pts, land=True)
    ap.store_mission(M.MAV_MISSION_TYPE_MISSION, items)
    while not ap.mission_valid:
        now += DT
        ap.tick(now, DT)
    ap.command(M.MAV_CMD_MISSION_START, (0, 0, 0, 0, 0, 0, 0), now)
    descending = []
    while ap.armed:
        now += DT
        ap.tick(now, DT)
        if ap.kin.vd_mps > 0.3:
            descending.append((ap.mode, ap.landed_state, build_mission_current(ap, now).seq))
        assert now < 600
    assert descending and all(d == (FlightMode.MISSION, LandedState.LANDING, len(items) - 1) for d in descending), \
        set(descending)
    assert ap.mode is FlightMode.MISSION and ap.mission_finished and len(items) - 1 in ap.reached
    assert any("Mission finished, landed" in t for _, t in ap.texts)
    assert abs(ap.kin.n_m - 20.0) < 1.5  # it landed at the item


def test_a_px4_that_keeps_its_mission_state_silent_is_simulated_too():
    from sim.messages import build_mission_current

    ap = Autopilot(1, HOME, 0.0, preflight_s=0.0)
    ap.faults.silent_mission_state = True
    ap.store_mission(M.MAV_MISSION_TYPE_MISSION, waypoint_mission([HOME], land=False))
    mc = build_mission_current(ap, 0.0)
    assert (mc.total, mc.mission_state, mc.mission_mode) == (len(ap.missions[M.MAV_MISSION_TYPE_MISSION]), 0, 0)
    assert ap.command(M.MAV_CMD_MISSION_START, (0, 0, 0, 0, 0, 0, 0), 0.1) == [M.MAV_RESULT_DENIED]  # not checked yet
