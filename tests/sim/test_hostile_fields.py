"""Every field a simulated vehicle accepts, checked: a table of hostile values and the answer each gets
(refused with the right ACK, or ignored and counted), and the vehicle flies on."""

import math

import pytest
from pymavlink.dialects.v20 import common as M

from gcs.protocol.px4 import CommandResult

from tests.sim.test_pymavlink_client import flying  # noqa: F401  (fixture)


def _param(name, value):
    return M.MAVLink_param_set_message(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)


def _item(lat_e7=473977420, lon_e7=85455940, z=20.0, p1=0.0, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
    return M.MAVLink_mission_item_int_message(1, 1, 0, frame, M.MAV_CMD_NAV_WAYPOINT, 0, 1, p1, 0, 0, math.nan,
                                              lat_e7, lon_e7, z)


def _legacy_item(x):
    return M.MAVLink_mission_item_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                          0, 0, 0, math.nan, x, 8.5455940, 20.0)


def _cmd(command, *p):
    p = list(p) + [0.0] * (7 - len(p))
    return M.MAVLink_command_long_message(1, 1, command, 0, *p)


def _local(x):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, x, 0, -5,
                                                           0, 0, 0, 0, 0, 0, 0, 0)


def _global(lat_e7, alt):
    return M.MAVLink_set_position_target_global_int_message(0, 1, 1, M.MAV_FRAME_GLOBAL_INT, 0x0FF8, lat_e7,
                                                            85455940, alt, 0, 0, 0, 0, 0, 0, 0, 0)


# (what, messages to send, the answer: message type and a check on it, or None when only counted)
TABLE = [
    ("PARAM_SET MPC_XY_CRUISE -1 (PX4 stores it; a divisor)", [_param("MPC_XY_CRUISE", -1.0)],
     ("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_CRUISE" and m.param_value == 5.0)),
    ("PARAM_SET MPC_XY_CRUISE NaN", [_param("MPC_XY_CRUISE", math.nan)],
     ("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_CRUISE" and m.param_value == 5.0)),
    ("PARAM_SET MPC_ACC_HOR 1e30", [_param("MPC_ACC_HOR", 1e30)],
     ("PARAM_VALUE", lambda m: m.param_id == "MPC_ACC_HOR" and m.param_value == 3.0)),
    ("mission item latitude 214 deg", [M.MAVLink_mission_count_message(1, 1, 1, 0), _item(lat_e7=2140000000)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_INVALID_PARAM5_X)),
    ("mission item longitude 200 deg", [M.MAVLink_mission_count_message(1, 1, 1, 0), _item(lon_e7=2000000000)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_INVALID_PARAM6_Y)),
    ("mission item altitude +inf", [M.MAVLink_mission_count_message(1, 1, 1, 0), _item(z=math.inf)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_INVALID_PARAM7)),
    ("mission item param1 +inf", [M.MAVLink_mission_count_message(1, 1, 1, 0), _item(p1=math.inf)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_INVALID_PARAM1)),
    ("legacy mission item latitude NaN", [M.MAVLink_mission_count_message(1, 1, 1, 0), _legacy_item(math.nan)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_INVALID_PARAM5_X)),
    ("NAV_TAKEOFF to +inf", [_cmd(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, math.inf)],
     ("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF and m.result == M.MAV_RESULT_DENIED)),
    ("NAV_TAKEOFF to 1e9 m", [_cmd(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, 1e9)],
     ("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF and m.result == M.MAV_RESULT_DENIED)),
    ("DO_REPOSITION latitude 214", [_cmd(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, 214.0, 8.5, 500.0)],
     ("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION and m.result == M.MAV_RESULT_DENIED)),
    ("SET_MESSAGE_INTERVAL of message 1e30", [_cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 1e30, 1000)],
     ("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL and m.result == M.MAV_RESULT_FAILED)),
    ("SET_MESSAGE_INTERVAL of +inf us (found by the fuzzer: GET_MESSAGE_INTERVAL crashed)",
     [_cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 33, math.inf), _cmd(M.MAV_CMD_GET_MESSAGE_INTERVAL, 33)],
     ("MESSAGE_INTERVAL", lambda m: m.message_id == 33 and m.interval_us > 0)),
    ("COMMAND_INT in frame 3", [M.MAVLink_command_int_message(1, 1, 3, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0,
                                                              math.nan, 473977420, 85455940, 20.0)],
     ("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION and m.result == CommandResult.UNSUPPORTED_MAV_FRAME)),
    ("COMMAND_INT DO_REPOSITION latitude 214", [M.MAVLink_command_int_message(
        1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan, 2140000000, 85455940, 500.0)],
     ("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_REPOSITION and m.result == M.MAV_RESULT_DENIED)),
    ("MISSION_COUNT 65535", [M.MAVLink_mission_count_message(1, 1, 65535, 0)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_NO_SPACE)),
    ("MISSION_REQUEST_INT 65535 with no download", [M.MAVLink_mission_request_int_message(1, 1, 65535, 0)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_ERROR)),
    ("legacy MISSION_REQUEST 7 with no download", [M.MAVLink_mission_request_message(1, 1, 7, 0)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_ERROR)),
    ("PARAM_REQUEST_READ index 30000", [M.MAVLink_param_request_read_message(1, 1, b"", 30000),
                                        M.MAVLink_param_request_read_message(1, 1, b"MPC_XY_CRUISE", -1)],
     ("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_CRUISE" and m.param_value == 5.0)),
    ("SETUP_SIGNING for another system", [M.MAVLink_setup_signing_message(99, 1, list(range(32)), 1),
                                          M.MAVLink_ping_message(0, 5, 0, 0)],
     ("PING", lambda m: m.seq == 5)),  # still unsigned: the key was not taken
    ("MISSION_COUNT of mission type 99", [M.MAVLink_mission_count_message(1, 1, 3, 99)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_UNSUPPORTED and m.mission_type == 99)),
    ("MISSION_CLEAR_ALL of mission type 99", [M.MAVLink_mission_clear_all_message(1, 1, 99)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_UNSUPPORTED and m.mission_type == 99)),
    ("MISSION_REQUEST_LIST of mission type 7", [M.MAVLink_mission_request_list_message(1, 1, 7)],
     ("MISSION_ACK", lambda m: m.type == M.MAV_MISSION_UNSUPPORTED and m.mission_type == 7)),
    ("MISSION_ACK of no transfer", [M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_ACCEPTED, 0)], None),
    ("PARAM_REQUEST_LIST (every parameter, each once)", [M.MAVLink_param_request_list_message(1, 1)],
     ("PARAM_VALUE", lambda m: m.param_count >= 20 and m.param_index == m.param_count - 1)),
    ("PING with the largest seq", [M.MAVLink_ping_message(2**64 - 1, 2**32 - 1, 0, 0)],
     ("PING", lambda m: m.seq == 2**32 - 1 and m.time_usec == 2**64 - 1)),
    ("an unknown command", [_cmd(31999)],
     ("COMMAND_ACK", lambda m: m.command == 31999 and m.result == M.MAV_RESULT_UNSUPPORTED)),
    ("local setpoint x = +inf", [_local(math.inf)], None),
    ("global setpoint latitude 214", [_global(2140000000, 500.0)], None),
    ("global setpoint altitude 1e30", [_global(473977420, 1e30)], None),
]


@pytest.mark.parametrize("what, msgs, answer", TABLE, ids=[t[0] for t in TABLE])
async def test_a_hostile_field_is_refused_and_the_vehicle_flies_on(flying, what, msgs, answer):
    sim, c = flying
    v = sim.vehicles[0]
    link = v.links["gcs"]
    before = link.counters.ignored + link.counters.refused_setpoints
    for m in msgs:
        c.mav.send(m)
    if answer is not None:
        kind, check = answer
        assert await c.wait(kind, check, timeout=3) is not None, what
    else:
        await c.collect(None, 0.3)
    if answer is None or (kind in ("PARAM_VALUE", "MISSION_ACK") and not what.startswith("PARAM_REQUEST_LIST")):
        assert link.counters.ignored + link.counters.refused_setpoints > before, what  # counted
    assert v.ap.param("MPC_XY_CRUISE") == 5.0 and v.ap.missions[M.MAV_MISSION_TYPE_MISSION] == []
    assert not v.ap.armed and v.ap.kin.on_ground  # nothing took it anywhere
    # and it goes on: heartbeats, positions, no tick error
    assert await c.wait("GLOBAL_POSITION_INT", lambda m: abs(m.lat / 1e7 - v.ap.home.lat_deg) < 1e-4) is not None
    assert sim.tick_errors == 0 and link.counters.handler_errors == 0


async def test_mission_set_current_answers_with_mission_current(flying):
    # found by the fuzzer (gcs.protocol.fuzz): the handler raised on any mission it could set
    sim, c = flying
    c.mav.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
    assert await c.wait("MISSION_REQUEST_INT") is not None
    c.mav.send(_item())
    assert (await c.wait("MISSION_ACK")).type == M.MAV_MISSION_ACCEPTED
    c.mav.send(M.MAVLink_mission_set_current_message(1, 1, 0))
    assert await c.wait("MISSION_CURRENT", lambda m: m.seq == 0 and m.total == 1) is not None
    assert sim.vehicles[0].links["gcs"].counters.handler_errors == 0
