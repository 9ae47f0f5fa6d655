"""Telemetry state from messages, without a socket."""

import pytest
from hypothesis import given, strategies as st

from gcs.protocol.px4 import MAVLINK as M
from gcs.vehicles.telemetry import VehicleTelemetry
from sim.messages import build_statustext_chunks


@given(st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), min_size=1, max_size=200))
def test_statustext_chunks_reassemble(text):
    state = VehicleTelemetry(1)
    msgs = build_statustext_chunks(4, text, 7)
    assert all(len(m.text) <= 50 for m in msgs)
    tx, rx = M.MAVLink(None, 1, 1), M.MAVLink(None)
    for m in msgs:  # through the wire encoding, as a GCS receives them
        state.update(rx.decode(bytearray(m.pack(tx))), 1.0)
    assert [t for _, _, t in state.statustexts] == [text.rstrip("\x00")]
    assert (len(msgs) == 1) == (len(text) <= 50)


def test_positions_no_vehicle_can_have_are_dropped_and_counted():
    state = VehicleTelemetry(1)
    tx, rx = M.MAVLink(None, 1, 1), M.MAVLink(None)

    def feed(msg):
        state.update(rx.decode(bytearray(msg.pack(tx))), 1.0)

    feed(M.MAVLink_local_position_ned_message(0, 1.0, 2.0, -3.0, 0, 0, 0))
    feed(M.MAVLink_local_position_ned_message(0, float("nan"), 2.0, -3.0, 0, 0, 0))
    feed(M.MAVLink_local_position_ned_message(0, 1e9, 2.0, -3.0, 0, 0, 0))
    assert state.local_ned_m == (1.0, 2.0, -3.0) and state.rejected == 2
    feed(M.MAVLink_home_position_message(473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    feed(M.MAVLink_home_position_message(2147483647, 2147483647, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))  # "unknown"
    feed(M.MAVLink_gps_global_origin_message(950000000, 85455940, 0))
    assert state.home.lat_deg == 47.397742 and state.ekf_origin is None and state.rejected == 4
    feed(M.MAVLink_global_position_int_message(0, 2140000000, 85455940, 488000, 0, 0, 0, 0, 0))  # latitude 214
    assert state.position is None and state.rejected == 5


def test_vehicle_texts_are_escaped_bounded_and_mavlink1_reads():
    state = VehicleTelemetry(1)
    tx1 = M.MAVLink(None, 1, 1)
    tx1.WIRE_PROTOCOL_VERSION = "1.0"
    rx = M.MAVLink(None)
    raw = M.MAVLink_statustext_message(4, b"\x1b]0;pwned\x07\x1b[2Jclear")
    msg = rx.decode(bytearray(raw.pack(tx1, force_mavlink1=True)))  # as ArduPilot sends it: no id, no chunk_seq
    assert not hasattr(msg, "chunk_seq") or msg.chunk_seq == 0
    state.update(msg, 1.0)
    assert state.statustexts[-1][2] == "\\x1b]0;pwned\\x07\\x1b[2Jclear"  # shown, never executed by a terminal
    tx2 = M.MAVLink(None, 1, 1)
    for k in range(3000):  # spam: whole texts and long texts never finished, each under its own id
        state.update(rx.decode(bytearray(M.MAVLink_statustext_message(6, b"spam %d" % k).pack(tx2))), 2.0)
        state.update(rx.decode(bytearray(M.MAVLink_statustext_message(6, b"x" * 50, k % 60000 + 1, 0).pack(tx2))), 2.0)
    assert len(state.statustexts) == 1000 and state.statustexts[-1][2] == "spam 2999"
    assert state.texts_received == 3001 and len(state._text_chunks) <= 8


_NAN, _INF = float("nan"), float("inf")
# (message with hostile fields, what the state must hold after it) for every message the GCS reads
GCS_TABLE = [
    (M.MAVLink_heartbeat_message(2, 12, 129, 0xFFFFFFFF, 4, 3), lambda s: s.armed and s.mode is None),
    (M.MAVLink_heartbeat_message(2, 3, 0, 12345, 255, 3), lambda s: s.mode is None and s.mode_changes[-1].name),
    (M.MAVLink_global_position_int_message(0, -2147483648, 2147483647, 0, 0, 0, 0, 0, 0),
     lambda s: s.position is None and s.rejected == 1),
    (M.MAVLink_local_position_ned_message(0, _INF, 0, 0, 0, 0, 0), lambda s: s.local_ned_m is None and s.rejected == 1),
    (M.MAVLink_local_position_ned_message(0, 0, _NAN, 0, 0, 0, 0), lambda s: s.local_ned_m is None and s.rejected == 1),
    (M.MAVLink_local_position_ned_message(0, 0, 0, 0, 0, _NAN, 0),  # a velocity the spread-out's guard would fly by
     lambda s: s.local_velocity_ned_mps is None and s.local_ned_m is None and s.rejected == 1),
    (M.MAVLink_local_position_ned_message(0, 0, 0, 0, 0, 0, 1e6),
     lambda s: s.local_velocity_ned_mps is None and s.rejected == 1),
    (M.MAVLink_home_position_message(950000000, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0),
     lambda s: s.home is None and s.rejected == 1),
    (M.MAVLink_gps_global_origin_message(0, 1900000000, 0), lambda s: s.ekf_origin is None and s.rejected == 1),
    (M.MAVLink_extended_sys_state_message(0, 200), lambda s: s.landed_state.name == "UNDEFINED"),
    (M.MAVLink_sys_status_message(0, 0, 0, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0), lambda s: s.battery_remaining is None),
    (M.MAVLink_statustext_message(0, b"\x1b[2J\x9b31m"), lambda s: "\\x1b[2J" in s.statustexts[-1][2]),
    (M.MAVLink_statustext_message(255, b"\xff\xfe not utf-8", 7, 255),  # the short last chunk of text 7
     lambda s: s.statustexts[-1][2].endswith(" not utf-8") and s.texts_received == 1),
    (M.MAVLink_mission_current_message(65535), lambda s: s.mission_seq == 65535),
    (M.MAVLink_attitude_message(0, _NAN, _INF, 0, 0, 0, 0), lambda s: True),
    (M.MAVLink_gps_raw_int_message(0, 255, 0, 0, 0, 0, 0, 0, 0, 255), lambda s: s.gps_fix == 255),
]


@pytest.mark.parametrize("msg, holds", GCS_TABLE, ids=[m.get_type() + str(i) for i, (m, _) in enumerate(GCS_TABLE)])
def test_every_message_the_gcs_reads_survives_hostile_fields(msg, holds):
    state = VehicleTelemetry(1)
    tx, rx = M.MAVLink(None, 1, 1), M.MAVLink(None)
    state.update(rx.decode(bytearray(msg.pack(tx))), 1.0)  # never raises
    assert holds(state)
