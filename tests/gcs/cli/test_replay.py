from pathlib import Path

from gcs.cli.main import main

DATA = Path(__file__).resolve().parents[2] / "data"


def test_replay_summary_and_plots(tmp_path, capsys):
    assert main(["replay", str(DATA / "px4_sitl_three_vehicles.tlog"), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "px4_sitl_three_vehicles.tlog: 14669 packets, 0 corrupt frames skipped, 3 vehicle(s)"
    assert sum("modes HOLD > TAKEOFF > HOLD > OFFBOARD > LAND > OFFBOARD" in l for l in out) == 3
    for png in ("track.png", "altitude.png", "modes.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"


def test_replay_of_a_corrupt_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "junk.tlog"
    bad.write_bytes(b"\x00\x01garbage" * 100)
    code = main(["replay", str(bad), "--out", str(tmp_path / "o")])
    cap = capsys.readouterr()
    assert code == 0 and "0 vehicle(s)" in cap.out  # nothing decodable: said, not a traceback
    assert main(["replay", str(tmp_path / "missing.tlog")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
