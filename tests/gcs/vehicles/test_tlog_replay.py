"""Replay the real logs and check the state rebuilt from them against what the logs hold."""

import math
from pathlib import Path

import pytest

from gcs.errors import GcsError
from gcs.protocol.px4 import FlightMode
from gcs.vehicles.tlog import TlogWriter, read_tlog, replay

DATA = Path(__file__).resolve().parents[2] / "data"


async def test_px4_offboard_mission_log_modes_and_arming():
    s = await replay(DATA / "px4_sitl_offboard_mission.tlog")
    assert s.packets == 9042 and s.bad_frames == 0
    v = s.fleet.vehicles[1]
    modes = [c.mode for c in v.mode_changes]
    dedup = [m for i, m in enumerate(modes) if i == 0 or m != modes[i - 1]]
    assert dedup == [FlightMode.HOLD, FlightMode.TAKEOFF, FlightMode.HOLD, FlightMode.OFFBOARD, FlightMode.MISSION,
                     FlightMode.HOLD, FlightMode.RETURN, FlightMode.HOLD]
    arms = [c.t_s for c in v.mode_changes if c.armed]
    disarms = [c.t_s for c in v.mode_changes if not c.armed and c.t_s > arms[0]]
    assert disarms[0] - arms[0] == pytest.approx(134, abs=3)
    assert v.home.lat_deg == pytest.approx(47.397742, abs=1e-4) and v.home.lon_deg == pytest.approx(8.545594, abs=1e-4)
    assert not v.armed and v.alt_rel_m < 1.0
    assert any("Takeoff" in t or "takeoff" in t for _, _, t in v.statustexts)


async def test_three_px4_vehicles_on_one_socket_are_demultiplexed():
    s = await replay(DATA / "px4_sitl_three_vehicles.tlog")
    assert sorted(s.fleet.vehicles) == [1, 2, 3]
    homes = [s.fleet.vehicles[i].home for i in (1, 2, 3)]
    east = [(h.lon_deg - homes[0].lon_deg) * 111_320 * math.cos(math.radians(h.lat_deg)) for h in homes]
    assert east == pytest.approx([0, 20, 40], abs=2)
    for v in s.fleet.vehicles.values():
        assert any(c.armed for c in v.mode_changes) and not v.armed
        assert v.mode is FlightMode.OFFBOARD  # PX4 returns to the user's last mode after landing


async def test_ardupilot_radio_log_corrupt_frames_counted_and_skipped():
    s = await replay(DATA / "ardupilot_real_quad_dronekit_flight_replay.tlog")
    assert s.packets == 76_791 and s.bad_frames == 1_314
    v = s.fleet.vehicles[1]
    assert v.mode is None  # ArduPilot's modes are not PX4's: kept raw
    assert v.position.lat_deg == pytest.approx(-35.362, abs=0.01) and v.position.lon_deg == pytest.approx(149.165, abs=0.01)
    cycles = sum(1 for a, b in zip(v.mode_changes, v.mode_changes[1:]) if not a.armed and b.armed)
    assert cycles >= 2


async def test_minimal_px4_bench_log():
    s = await replay(DATA / "px4_2014_bench_heartbeat_aau.tlog")
    v = s.fleet.vehicles[1]
    assert not v.armed and v.mode_changes and s.duration_s == pytest.approx(60, abs=5)


def test_writer_round_trip(tmp_path):
    from pymavlink.dialects.v20 import common as M

    mav = M.MAVLink(None, 1, 1)
    msgs = [M.MAVLink_heartbeat_message(2, 12, 29, 50593792, 3, 3), M.MAVLink_global_position_int_message(1, 473977420, 85455940, 488000, 0, 0, 0, 0, 0)]
    with TlogWriter(tmp_path / "x.tlog") as w:
        for i, m in enumerate(msgs):
            w.write(m.pack(mav), 1_700_000_000.0 + i)
    back = list(read_tlog(tmp_path / "x.tlog"))
    assert [m.get_type() for _, m in back] == ["HEARTBEAT", "GLOBAL_POSITION_INT"]
    assert back[1][0] == pytest.approx(1_700_000_001.0)


def test_missing_log_is_a_clear_error(tmp_path):
    with pytest.raises(GcsError, match="no such telemetry log"):
        list(read_tlog(tmp_path / "nope.tlog"))
