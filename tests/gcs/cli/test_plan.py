import json

import numpy as np
import pytest

from gcs.cli.main import main


def run(capsys, *argv):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_plan_writes_path_metrics_grid_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    code, stdout, _ = run(capsys, "plan", "--scenario", "paper", "--flight-level", "7", "--out", str(out))
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"path.csv", "path.json", "metrics.json", "grid.npz", "path_3d.png", "profile.png"}
    path = json.loads((out / "path.json").read_text())
    assert path["points_ijk"][0] == [30, 40, 25] and path["points_ijk"][-1] == [112, 40, 30]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["level"]["share_within_1"] >= 0.9
    csv = (out / "path.csv").read_text().splitlines()
    assert csv[0].startswith("i,j,k,x_east_m") and len(csv) == len(path["points_ijk"]) + 1
    assert "within +-1 cell" in stdout
    for png in ("path_3d.png", "profile.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The grid file replans to the same path.
    again = tmp_path / "again"
    code, _, _ = run(capsys, "plan", "--grid", str(out / "grid.npz"), "--start", "30,40,25", "--goal", "112,40,30",
                     "--flight-level", "7", "--out", str(again))
    assert code == 0
    assert json.loads((again / "path.json").read_text())["points_ijk"] == path["points_ijk"]


def _heightmap(tmp_path, h):
    f = tmp_path / "h.npy"
    np.save(f, h)
    return str(f)


@pytest.mark.parametrize("args, words", [
    (["--start", "30,40,2"], "inside terrain"),
    (["--goal", "130,40,30"], "outside the grid"),
    (["--start", "112,40,30", "--goal", "112,40,30"], "same cell"),
    (["--flight-level", "7", "--p1", "0"], "argument --p1: must be a positive number"),
    (["--flight-level", "7", "--p2", "-1"], "argument --p2: must be a positive number"),
    (["--alpha", "0"], "argument --alpha: must be a positive number"),
    (["--start", "1,2"], "expected I,J,K (grid indices) or LAT,LON,HEIGHT_AGL_M"),
])
def test_plan_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, args, words):
    out = tmp_path / "never"
    code, _, err = run(capsys, "plan", "--out", str(out), *args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and words in err
    assert not out.exists()


@pytest.mark.parametrize("make, extra, words", [
    (lambda: np.array([[10.0, np.nan], [5.0, 5.0]]), ["--cell-m", "10", "--nz", "8"], "NaN"),
    (lambda: np.full((3, 3), 500.0), ["--cell-m", "10", "--nz", "8"], "vertical extent"),
    (lambda: np.zeros((0, 0)), ["--cell-m", "10", "--nz", "8"], "non-empty"),
    (lambda: np.zeros((3, 3)), ["--cell-m", "0", "--nz", "8"], "argument --cell-m: must be a positive number"),
    (lambda: np.zeros((3, 3)), ["--cell-m", "-5", "--nz", "8"], "argument --cell-m: must be a positive number"),
])
def test_heightmap_bad_input(tmp_path, capsys, make, extra, words):
    out = tmp_path / "never"
    code, _, err = run(capsys, "plan", "--heightmap", _heightmap(tmp_path, make()), *extra,
                       "--start", "0,0,5", "--goal", "1,1,5", "--out", str(out))
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_enclosed_goal_on_a_heightmap_grid(tmp_path, capsys):
    from gcs.files.plan_output import save_grid
    from planner.grid import Grid

    occ = np.zeros((10, 10, 10), bool)
    occ[:, :, 0] = True
    occ[3:8, 3:8, 3:8] = True
    occ[4:7, 4:7, 4:7] = False
    save_grid(tmp_path / "g.npz", Grid(occ, 15.0))
    out = tmp_path / "never"
    code, _, err = run(capsys, "plan", "--grid", str(tmp_path / "g.npz"), "--start", "1,1,2", "--goal", "5,5,5", "--out", str(out))
    assert code == 2 and "cannot be reached" in err and not out.exists()


def test_corrupt_grid_file(tmp_path, capsys):
    f = tmp_path / "bad.npz"
    f.write_bytes(b"not a zip at all")
    code, _, err = run(capsys, "plan", "--grid", str(f), "--start", "1,1,2", "--goal", "5,5,5", "--out", str(tmp_path / "x"))
    assert code == 2 and "cannot read" in err and len(err.strip().splitlines()) == 1
