from pathlib import Path

import pytest

from gcs.cli.main import main

DATA = Path(__file__).resolve().parents[2] / "data"


def test_replay_summary_and_plots(tmp_path, capsys):
    assert main(["replay", str(DATA / "px4_sitl_three_vehicles.tlog"), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "px4_sitl_three_vehicles.tlog: 14669 packets, 0 corrupt frames skipped, 3 vehicle(s)"
    # PX4's own names for its modes (pymavlink's map: AUTO.LOITER is LOITER, QGroundControl's "Hold")
    assert sum("quadrotor, px4, armed 6" in l and "modes LOITER > TAKEOFF > LOITER > OFFBOARD > LAND > OFFBOARD" in l
               for l in out) == 3
    # how each ends, from its last heartbeat and EXTENDED_SYS_STATE: the check of a fleet's safe end from its log
    assert sum(l.endswith("ends disarmed, on the ground") for l in out) == 3
    assert "3 of 3 vehicle(s) end disarmed on the ground (their last heartbeat and landed state)" in out
    for png in ("track.png", "altitude.png", "modes.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("name, expected", [
    ("ardupilot_real_quad_dronekit_flight_replay.tlog",  # MAVLink 1 STATUSTEXT: no id, no chunk_seq
     "system 1: quadrotor, ardupilotmega, armed 430 s, modes STABILIZE > LOITER > AUTO > LOITER > STABILIZE"),
    ("px4_2014_bench_heartbeat_aau.tlog", "system 1: quadrotor, px4, armed 0 s, modes MANUAL"),
    ("px4_sitl_offboard_mission.tlog", "system 1: quadrotor, px4, armed 135 s, modes LOITER > TAKEOFF > LOITER > "
     "OFFBOARD > MISSION > LOITER > RTL > LOITER"),
])
def test_every_real_log_reads(tmp_path, capsys, name, expected):
    assert main(["replay", str(DATA / name), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert expected in out, out


def test_a_log_armed_throughout_counts_its_whole_time(tmp_path, capsys):
    from pymavlink.dialects.v20 import common as M

    from gcs.vehicles.tlog import TlogWriter

    mav, path = M.MAVLink(None, 1, 1), tmp_path / "plane.tlog"
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_PX4, 128 | 1, 0x04040000, 4, 3)
    with TlogWriter(path) as w:  # a PX4 plane armed from its first heartbeat to its last, in MISSION
        for k in range(31):
            w.write(hb.pack(mav), 1_700_000_000.0 + k)
    assert main(["replay", str(path), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "system 1: fixed_wing, px4, armed 30 s, modes MISSION, ends ARMED" in out
    assert "0 of 1 vehicle(s) end disarmed on the ground" in out


def test_replay_of_a_corrupt_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "junk.tlog"
    bad.write_bytes(b"\x00\x01garbage" * 100)
    code = main(["replay", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "junk.tlog: no vehicle in its" in err[0]  # not four empty plots
    assert not (tmp_path / "o").exists()
    assert main(["replay", str(tmp_path / "missing.tlog")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
