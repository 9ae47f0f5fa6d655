"""``fm2gcs fly`` and ``fm2gcs demo`` refuse bad input in one line, before anything is written or flown."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize("shape, why", [("polygon:2,100", "at least 3 sides"), ("polygon:5,3000", "wider than the map"),
                                        ("block:99,75", "does not fit where it starts"),
                                        ("block:99,5", "only 0.33 cells apart where it starts")])
def test_fly_with_a_bad_shape_is_one_line_and_writes_nothing(tmp_path, shape, why):
    run_dir = tmp_path / "run"
    out = subprocess.run([sys.executable, "-m", "gcs.cli.main", "fly", "--connect", "udpin://127.0.0.1:0",
                          "--shape", shape, "--out", str(run_dir)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and why in out.stderr, out.stderr
    assert not run_dir.exists()


def test_demo_with_a_goal_off_the_map_is_one_line_and_writes_nothing(tmp_path):
    run_dir = tmp_path / "demo"
    out = subprocess.run([sys.executable, "-m", "gcs.cli.main", "demo", "--goal", "500,40,20", "--out", str(run_dir)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "outside the grid" in out.stderr, out.stderr
    assert not run_dir.exists()


@pytest.mark.parametrize("args, why", [
    (["--connect", "tcp://127.0.0.1:1"], "only UDP is supported"),
    (["--connect", "udpin://127.0.0.1:0", "--rate", "nan"], "argument --rate: must be a finite number"),
    (["--connect", "udpin://127.0.0.1:0", "--max-distance-m", "-5"], "argument --max-distance-m: must be a positive"),
    (["--connect", "udpin://127.0.0.1:0", "--origin", "47.3,8.5,nan"], "LAT,LON,ALT"),
])
def test_fly_with_a_bad_option_is_one_line_and_writes_nothing(tmp_path, args, why):
    run_dir = tmp_path / "run"
    out = subprocess.run([sys.executable, "-m", "gcs.cli", "fly", *args, "--out", str(run_dir)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and why in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
    assert not run_dir.exists()
