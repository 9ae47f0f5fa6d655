"""Simulator answers measured on PX4 SITL: reposition, message intervals, global setpoints, mission edge cases."""

import asyncio
import math

import numpy as np
import time

import pytest
from pymavlink.dialects.v20 import common as M

from gcs.protocol.geo import NedFrame
from gcs.protocol.px4 import CommandResult
from gcs.vehicles.telemetry import VehicleTelemetry
from tests.sim.test_pymavlink_client import flying  # noqa: F401  (fixture)


@pytest.fixture
async def airborne(flying):
    sim, c = flying
    c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    c.cmd(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, 488.0 + 10.0)
    assert await c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_IN_AIR, timeout=10)
    return sim, c


def _home_frame(sim):
    return NedFrame(sim.vehicles[0].ap.home)


async def test_do_reposition_flies_there_in_hold(airborne):
    sim, c = airborne
    lat, lon, _ = _home_frame(sim).to_geodetic([20.0, 0.0, 0.0])
    c.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
                           int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), 488.0 + 12.0)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    # frames other than GLOBAL_INT are refused as PX4 does (ACK 9)
    c.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0,
                           math.nan, 0, 0, 12.0)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack.result == CommandResult.UNSUPPORTED_MAV_FRAME
    # LOCAL_POSITION_NED is about the EKF origin (GPS_GLOBAL_ORIGIN), which is not home (as on PX4)
    ex, _, ez = NedFrame(sim.vehicles[0].ap.origin).from_geodetic([float(lat), float(lon), 488.0 + 12.0])
    pos = await c.wait("LOCAL_POSITION_NED", lambda m: abs(m.x - ex) < 1.0 and abs(m.z - ez) < 1.0, timeout=10)
    assert pos is not None
    hb = await c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.custom_mode == 50593792  # AUTO.LOITER
    # invalid coordinates (NaN as int32) are denied
    c.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan,
                           0x7FF80000, 0x7FF80000, 500.0)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack.result == M.MAV_RESULT_DENIED


def _rates_hz_of_its_time(msgs) -> dict[str, float]:
    """Messages per second of the vehicle's own clock (time_boot_ms) over what was collected."""
    boots = [m.time_boot_ms for m in msgs]
    span_s = (max(boots) - min(boots)) / 1000.0
    kinds = {m.get_type() for m in msgs}
    return {k: (sum(m.get_type() == k for m in msgs) - 1) / span_s for k in kinds}


async def test_the_gcs_link_streams_px4s_normal_mode_rates_until_a_ground_station_asks(flying):
    # PX4 SITL's GCS link runs MAVLink's "normal" mode (mavlink_main.cpp): LOCAL_POSITION_NED at 1 Hz,
    # GLOBAL_POSITION_INT 5, ATTITUDE 15; what a ground station reads faster, it must ask for
    sim, c = flying
    kinds = ["LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ATTITUDE"]
    rates = _rates_hz_of_its_time(await c.collect(kinds, 3.0))  # 12 s of its time at 4x
    assert 0.7 <= rates["LOCAL_POSITION_NED"] <= 1.3, rates
    assert 4.0 <= rates["GLOBAL_POSITION_INT"] <= 6.0 and 13.0 <= rates["ATTITUDE"] <= 17.0, rates
    c.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100000)
    assert (await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL)).result == 0
    await c.collect(kinds, 0.3)
    rates = _rates_hz_of_its_time(await c.collect(kinds, 2.0))
    assert 8.5 <= rates["LOCAL_POSITION_NED"] <= 11.5, rates


async def test_set_message_interval_sets_the_rate(airborne):
    sim, c = airborne
    c.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 200000)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    await c.collect("GLOBAL_POSITION_INT", 0.3)  # let the new rate settle
    got = await c.collect("GLOBAL_POSITION_INT", 2.0)
    # 5 Hz of simulated time at speed 4 = 20 per wall second
    assert 34 <= len(got) <= 46, len(got)
    c.cmd(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    iv = await c.wait("MESSAGE_INTERVAL", lambda m: m.message_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    assert iv.interval_us == 200000
    c.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1)
    await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL)
    await c.collect("GLOBAL_POSITION_INT", 0.2)
    assert await c.collect("GLOBAL_POSITION_INT", 1.0) == []
    c.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, 100000)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert ack.result == M.MAV_RESULT_FAILED


async def _stream_global(c, frame, lat, lon, alt, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        c.mav.set_position_target_global_int_send(0, 1, 1, frame, 0x0FF8, lat, lon, alt, 0, 0, 0, 0, 0, 0, 0, 0)
        await asyncio.sleep(0.05)


async def test_global_int_setpoints_frames_5_and_6_fly_and_frame_3_is_refused(airborne):
    sim, c = airborne
    lat, lon, _ = _home_frame(sim).to_geodetic([0.0, 15.0, 0.0])
    lat_i, lon_i = int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7))
    await _stream_global(c, M.MAV_FRAME_GLOBAL_INT, lat_i, lon_i, 488.0 + 8.0, 0.3)
    c.cmd(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    await _stream_global(c, M.MAV_FRAME_GLOBAL_INT, lat_i, lon_i, 488.0 + 8.0, 3.0)
    ap = sim.vehicles[0].ap
    assert ap.mode.name == "OFFBOARD"
    n, e, d = np.subtract(ap.position_ned, ap.home_ned)  # from home (the local frame is about the EKF origin)
    assert abs(e - 15.0) < 0.5 and abs(n) < 0.5 and abs(-d - 8.0) < 0.5
    # frame 6: altitude above home (PX4 SITL flew 12 m to 11.1-11.4 m; the simulator flies it exactly)
    await _stream_global(c, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, lat_i, lon_i, 12.0, 3.0)
    n, e, d = np.subtract(ap.position_ned, ap.home_ned)
    assert abs(e - 15.0) < 0.5 and abs(-d - 12.0) < 1.0
    # frame 3 is refused with a STATUSTEXT for every message and counts as no stream: failsafe follows
    refused0 = sim.vehicles[0].links["gcs"].counters.refused_setpoints
    await c.collect(None, 0.3)  # drain what queued up while the test only sent (the socket buffer is finite)
    await _stream_global(c, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, lat_i, lon_i, 20.0, 0.3)
    # the text is longer than one STATUSTEXT: PX4 sends it in chunks that the GCS reassembles
    state = VehicleTelemetry(1)
    for m in await c.collect("STATUSTEXT", 0.5):
        state.update(m, 0.0)
    assert "SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame 3" in [t for _, _, t in state.statustexts]
    assert sim.vehicles[0].links["gcs"].counters.refused_setpoints > refused0
    hb = await c.wait("HEARTBEAT", lambda m: m.custom_mode == 84148224, timeout=3)
    assert hb is not None


async def test_mission_upload_timeout_keeps_the_old_mission(airborne):
    sim, c = airborne
    c.mav.mission_count_send(1, 1, 3, M.MAV_MISSION_TYPE_MISSION)
    reqs = await c.collect("MISSION_REQUEST_INT", 0.5)
    assert len(reqs) >= 3 and all(r.seq == 0 for r in reqs)  # re-requested every 0.26 s simulated
    text = await c.wait("STATUSTEXT", lambda m: m.text == "Operation timeout", timeout=3)
    assert text is not None and text.severity == M.MAV_SEVERITY_CRITICAL
    assert sim.vehicles[0].ap.missions[M.MAV_MISSION_TYPE_MISSION] == []


async def test_legacy_mission_item_switches_to_mission_request(airborne):
    sim, c = airborne
    c.mav.mission_count_send(1, 1, 2, M.MAV_MISSION_TYPE_MISSION)
    assert (await c.wait("MISSION_REQUEST_INT", lambda m: m.seq == 0)) is not None
    home = sim.vehicles[0].ap.home
    c.mav.mission_item_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, 1, 1, 0, 2, 0,
                            math.nan, home.lat_deg, home.lon_deg, 10.0)
    req = await c.wait("MISSION_REQUEST", lambda m: m.seq == 1)
    assert req is not None  # legacy answer -> legacy request
    c.mav.mission_item_send(1, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0,
                            math.nan, home.lat_deg + 1e-4, home.lon_deg, 0.0)
    ack = await c.wait("MISSION_ACK", lambda m: True)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    items = sim.vehicles[0].ap.missions[M.MAV_MISSION_TYPE_MISSION]
    assert [i.command for i in items] == [M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND]
    # MISSION_ITEM carries degrees in a float32: one ulp at 47 deg is 3.8e-6 deg (38 units of 1e-7)
    assert abs(items[1].x - round((home.lat_deg + 1e-4) * 1e7)) <= 38


async def _upload(c, items):
    c.mav.mission_count_send(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
    for seq in range(len(items)):
        req = await c.wait("MISSION_REQUEST_INT", lambda m, s=seq: m.seq == s)
        assert req is not None
        c.mav.send(items[seq])
    return await c.wait("MISSION_ACK")


async def test_a_first_waypoint_beyond_mis_dist_1wp_is_stored_but_never_started(flying):
    sim, c = flying
    c.mav.param_set_send(1, 1, b"MIS_DIST_1WP", 300.0, M.MAV_PARAM_TYPE_REAL32)
    assert await c.wait("PARAM_VALUE", lambda m: m.param_id == "MIS_DIST_1WP") is not None
    home = sim.vehicles[0].ap.home

    def waypoint(north_m):
        lat = home.lat_deg + north_m / 111_200
        return M.MAVLink_mission_item_int_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                                                  0, 1, 0, 0, 0, math.nan, int(lat * 1e7), int(home.lon_deg * 1e7), 10)

    ack = await _upload(c, [waypoint(500.0)])
    assert ack.type == M.MAV_MISSION_ACCEPTED  # PX4 stores it, then its feasibility check says no
    text = await c.wait("STATUSTEXT", lambda m: m.text.startswith("First waypoint too far away"), timeout=3)
    assert text is not None and text.text.endswith("m, 300 max") and text.severity == M.MAV_SEVERITY_CRITICAL
    c.cmd(M.MAV_CMD_MISSION_START, 0, 0)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_MISSION_START)
    assert ack.result == M.MAV_RESULT_DENIED and not sim.vehicles[0].ap.armed
    await c.collect(None, 0.3)  # what queued up (repeated requests and acks of the first upload)
    ack = await _upload(c, [waypoint(100.0)])  # within the limit: startable once PX4 has checked it
    assert ack.type == M.MAV_MISSION_ACCEPTED
    c.cmd(M.MAV_CMD_MISSION_START, 0, 0)  # at once after the upload, as SITL answered a first ground station
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_MISSION_START)
    assert ack.result == M.MAV_RESULT_DENIED and not sim.vehicles[0].ap.armed
    # what a ground station waits for: MISSION_CURRENT saying NOT_STARTED (mission_state 2) for the new mission
    assert await c.wait("MISSION_CURRENT", lambda m: m.mission_state == 2 and m.total == 1, timeout=5) is not None
    await c.collect(None, 0.3)
    c.cmd(M.MAV_CMD_MISSION_START, 0, 0)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_MISSION_START)
    assert ack.result == M.MAV_RESULT_ACCEPTED
