"""Bad input everywhere a user types: each command, option and file reader answers one line on stderr
naming what and where, exit status 2, no traceback, and nothing written (``fm2gcs`` in its own process)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest


def _files(tmp):
    """Bad files of each kind a command reads."""
    (tmp / "folder").mkdir()
    (tmp / "text.txt").write_text("not a grid")
    np.save(tmp / "nan.npy", np.full((20, 20), np.nan))
    np.save(tmp / "flat1d.npy", np.zeros(20))
    (tmp / "items1.plan").write_text(json.dumps({"fileType": "Plan", "mission": {"items": [1]}}))
    (tmp / "inf.plan").write_text('{"fileType": "Plan", "mission": {"items": [{"type": "SimpleItem", "command": 16, '
                                  '"frame": 3, "params": [Infinity, 0, 0, 0, 47.4, 8.5, 10]}]}}')
    (tmp / "lat95.plan").write_text(json.dumps({"fileType": "Plan", "mission": {"items": [
        {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, 0, 95, 8.5, 10]}]}}))
    (tmp / "nested.plan").write_text('{"fileType": "Plan", "mission": ' + "[" * 100000 + "]" * 100000 + "}")
    (tmp / "junk.key").write_text("0123")
    (tmp / "zero.key").write_text("00" * 32)
    (tmp / "nanalt.plan").write_text(json.dumps({"fileType": "Plan", "mission": {"items": [
        {"type": "SimpleItem", "command": 16, "frame": 3, "params": [0, 0, 0, 0, 47.4, 8.5, None]}]}}))
    (tmp / "shape.csv").write_text("forward,left,up\nx,1,2\n")
    (tmp / "runs_in_proc.toml").write_text('fleet = "a"\nruns_dir = "/proc/fm2gcs-runs"\n')
    os.mkfifo(tmp / "fifo.plan")  # reading it would block for ever: refused by its type before it is opened
    (tmp / "binary.plan").write_bytes(bytes(range(256)) * 4)
    (tmp / "truncated.npz").write_bytes(b"PK\x03\x04" + bytes(60))  # a zip's first bytes, then nothing
    np.savez(tmp / "other.npz", x=np.ones(3))
    np.save(tmp / "bool.npy", np.zeros((20, 20), dtype=bool))
    np.save(tmp / "complex.npy", np.zeros((20, 20), dtype=complex))
    np.save(tmp / "ground.npy", np.zeros((20, 20)))
    (tmp / "dem_missing.toml").write_text('fleet = "a"\ndem = "/no/such/dem.tif"\n')
    (tmp / "password_missing.toml").write_text('fleet = "a"\n[broker]\npassword_file = "/no/such/password"\n')
    with open(tmp / "huge.plan", "wb") as f:  # 17 MiB, sparse: refused by its size before it is read
        f.truncate(17 * 1024 * 1024)


UDP = "udpin://127.0.0.1:0"
# (arguments, a piece of the one line that names the problem); {t} is the test's folder
TABLE = [
    (["sim", "--speed", "0"], "argument --speed: must be a time scale from 0.1 to 50"),
    (["sim", "--speed", "nan"], "argument --speed: must be a finite number"),
    (["sim", "--vehicles", "0"], "argument --vehicles: must be a number of vehicles from 1 to 255"),
    (["sim", "--vehicles", "100000"], "from 1 to 255"),
    (["sim", "--spacing", "nan"], "argument --spacing: must be a finite number"),
    (["sim", "--battery-s", "0"], "argument --battery-s: must be a positive number"),
    (["sim", "--per-row", "0"], "argument --per-row:"),
    (["sim", "--preflight-s", "-1"], "argument --preflight-s: must be a number >= 0"),
    (["sim", "--gcs-port-base", "70000"], "argument --gcs-port-base: must be a UDP port"),
    (["sim", "--home", "95,8,0"], "argument --home"),
    (["sim", "--home", "47,8,nan"], "argument --home"),
    (["sim", "--fault", "0:gcs:bogus=1"], "unknown fault 'bogus'"),
    (["sim", "--fault", "0:gcs:loss=2"], "fault loss must be a share from 0 to 1"),
    (["sim", "--fault", "0:gcs:delay_s=-1"], "fault delay_s must be a number >= 0"),
    (["sim", "--fault", "9:gcs:loss=0.1"], "no vehicle 9"),
    (["sim", "--fault", "x"], "bad --fault 'x'"),
    (["sim", "--param", "MPC_XY_CRUISE=-1"], "MPC_XY_CRUISE must be a number from 0.5 to 20"),
    (["sim", "--param", "NOPE=1"], "no parameter 'NOPE'"),
    (["sim", "--signing-key-file", "{t}/junk.key"], "junk.key: a signing key is 32 raw bytes or 64 hexadecimal"),
    (["plan", "--out", "{t}/text.txt"], "argument --out: '{t}/text.txt' is a file, not a folder"),
    (["plan", "--out", "{t}/p", "--p1", "nan"], "argument --p1: must be a finite number"),
    (["plan", "--out", "{t}/p", "--p2", "1e9"], "argument --p2: must be from 0.01 to 100"),
    (["plan", "--out", "{t}/p", "--flight-level", "-3"], "argument --flight-level"),
    (["plan", "--out", "{t}/p", "--start", "1,2"], "argument --start"),
    (["plan", "--out", "{t}/p", "--heightmap", "{t}/nan.npy", "--cell-m", "15", "--nz", "40", "--start", "1,1,5",
      "--goal", "10,10,5"], "nan.npy"),
    (["plan", "--out", "{t}/p", "--heightmap", "{t}/flat1d.npy", "--cell-m", "15", "--nz", "40", "--start", "1,1,5",
      "--goal", "10,10,5"], "flat1d.npy"),
    (["plan", "--out", "{t}/p", "--heightmap", "{t}/text.txt", "--cell-m", "15", "--nz", "40", "--start", "1,1,5",
      "--goal", "10,10,5"], "text.txt"),
    (["plan", "--out", "{t}/p", "--grid", "{t}/text.txt", "--start", "1,1,5", "--goal", "10,10,5"], "text.txt"),
    (["plan", "--out", "{t}/p", "--cell-m", "-1"], "argument --cell-m: must be a positive number"),
    (["status", UDP, "--connect-timeout", "nan"], "argument --connect-timeout: must be a finite number"),
    (["status", UDP, "--sysid", "300"], "argument --sysid: must be a MAVLink system id from 1 to 255"),
    (["status", "tcp://x:1"], "only UDP is supported"),
    (["mission", "upload", "{t}/items1.plan", "--to", UDP], "mission item 0: is 1, not an item object"),
    (["mission", "upload", "{t}/inf.plan", "--to", UDP], "mission item 0: param1 is infinite"),
    (["mission", "upload", "{t}/lat95.plan", "--to", UDP], "is no place on Earth"),
    (["mission", "upload", "{t}/nanalt.plan", "--to", UDP], "mission item 0: the altitude is not finite"),
    (["mission", "upload", "{t}/nested.plan", "--to", UDP], "nested too deeply"),
    (["mission", "upload", "{t}/folder", "--to", UDP], "argument FILE.plan: '{t}/folder' is a folder, not a file"),
    (["mission", "upload", "{t}/fifo.plan", "--to", UDP], "fifo.plan' is not a regular file (a FIFO"),
    (["mission", "upload", "{t}/huge.plan", "--to", UDP], "huge.plan' holds 17825792 bytes, more than a plan may (16 MiB)"),
    (["mission", "upload", "/dev/zero", "--to", UDP], "'/dev/zero' is not a regular file"),
    (["mission", "download", "{t}/folder", "--from", UDP], "is a folder, not a file"),
    (["replay", "{t}/folder"], "argument FILE.tlog: '{t}/folder' is a folder, not a file"),
    (["replay", "{t}/none.tlog"], "argument FILE.tlog: '{t}/none.tlog': no such file"),
    (["replay", "{t}/fifo.plan"], "is not a regular file"),
    (["replay", "{t}/nan.npy", "--out", "{t}/text.txt"], "is a file, not a folder"),
    (["replay", "{t}/text.txt"], "text.txt: no vehicle in its 1 packets (1 corrupt frames): not a MAVLink telemetry log"),
    (["replay", "{t}/items1.plan"], "not a MAVLink telemetry log"),
    (["fly", "--connect", UDP, "--rate", "0"], "argument --rate: must be a setpoint rate in Hz from 1 to 500"),
    (["fly", "--connect", UDP, "--rate", "1e300"], "argument --rate: must be a setpoint rate in Hz from 1 to 500"),
    (["fly", "--connect", UDP, "--speed", "1e300"], "argument --speed: must be a time scale from 0.1 to 50"),
    (["fly", "--connect", UDP, "--flight-level", "1000000"], "argument --flight-level: must be a number of cells"),
    (["signing", "setup", "--to", UDP, "--key-file", "{t}/zero.key"], "the signing key is not random"),
    (["fly", "--connect", UDP, "--speed", "inf"], "argument --speed: must be a finite number"),
    (["fly", "--connect", UDP, "--hold-level-gain", "nan"], "argument --hold-level-gain: must be a finite number"),
    (["fly", "--connect", UDP, "--anchor", "-1"], "argument --anchor: must be a MAVLink system id"),
    (["fly", "--connect", UDP, "--out", "{t}/text.txt"], "argument --out: '{t}/text.txt' is a file"),
    (["fly", "--connect", UDP, "--lost-link-wait-s", "nan"], "argument --lost-link-wait-s: must be a finite"),
    (["fly", "--connect", UDP, "--signing-key-file", "{t}/junk.key"], "junk.key: a signing key is"),
    (["fly", "--connect", UDP, "--signing-key-file", "{t}/none.key"], "argument --signing-key-file: '{t}/none.key': no such"),
    (["fly", "--connect", UDP, "--signing-key-file", "/dev/urandom"], "argument --signing-key-file: '/dev/urandom' is not a"),
    (["fly", "--connect", UDP, "--events", "{t}/fifo.plan"], "argument --events: '{t}/fifo.plan' is not a regular file"),
    (["fly", "--connect", UDP, "--zones", "/dev/zero"], "argument --zones: '/dev/zero' is not a regular file"),
    (["fly", "--connect", UDP, "--dem", "{t}/folder"], "argument --dem: '{t}/folder' is a folder"),
    (["plan", "--out", "{t}/p", "--grid", "{t}/fifo.plan"], "argument --grid: '{t}/fifo.plan' is not a regular"),
    (["serve", "--config", "{t}/fifo.plan"], "argument --config: '{t}/fifo.plan' is not a regular file"),
    (["serve", "--fleet", "a", "--runs-dir", "/proc/fm2gcs-runs"], "argument --runs-dir: '/proc/fm2gcs-runs': nothing can be written in '/proc'"),
    (["serve", "--config", "{t}/runs_in_proc.toml"], "runs_dir: '/proc/fm2gcs-runs': nothing can be written in '/proc'"),
    (["plan", "--out", "{t}/text.txt/sub"], "argument --out: '{t}/text.txt/sub' is under '{t}/text.txt', which is a file"),
    (["plan", "--out", ""], "argument --out: an empty name is no folder"),
    (["demo", "--out", "/sys/fm2gcs-demo"], "argument --out: '/sys/fm2gcs-demo': nothing can be written in '/sys'"),
    (["replay", "{t}/text.txt", "--out", "/proc/fm2gcs-plots"], "nothing can be written in '/proc'"),
    (["mission", "download", "{t}/text.txt/x.plan", "--from", UDP], "is under '{t}/text.txt', which is a file"),
    (["serve", "--fleet", "a", "--broker-password-file", "{t}/huge.plan"], "more than a password file may (4 KiB)"),
    (["fly", "--connect", UDP, "--shape", "offsets:{t}/shape.csv"], "shape.csv"),
    (["fly", "--connect", UDP, "--shape", "offsets:{t}/fifo.plan"], "'{t}/fifo.plan' is not a regular file"),
    (["fly", "--connect", UDP, "--shape", "offsets:/dev/zero"], "'/dev/zero' is not a regular file"),
    (["fly", "--connect", UDP, "--shape", "offsets:{t}/huge.plan"], "more than a file of offsets may (1 MiB)"),
    (["fly", "--connect", UDP, "--shape", "polygon:2,100"], "at least 3 sides"),
    (["fly", "--connect", UDP, "--goal", "500,40,20"], "outside the grid"),
    (["fly", "--connect", UDP, "--origin", "47.3,8.5,nan"], "LAT,LON,ALT"),
    (["demo", "--speed", "0"], "argument --speed: must be a positive number"),
    (["demo", "--out", "{t}/text.txt"], "is a file, not a folder"),
    (["reproduce", "case2", "--out", "{t}/text.txt"], "is a file, not a folder"),
    (["bench", "planner", "--repeat", "0"], "argument --repeat: must be a number of runs from 1 to 100"),
    (["bench", "link", "--uploads", "-1"], "argument --uploads"),
    (["bench", "replan", "--vehicles", "101"], "argument --vehicles: must be a number of vehicles from 2 to 100"),
    (["bench", "fuzz", "--dem", "{t}/text.txt"], "unrecognized arguments: --dem"),  # each bench its own options
    (["bench", "planner", "--json", "--frames", "5"], "unrecognized arguments: --frames 5"),
    (["signing", "setup", "--to", UDP, "--key-file", "{t}/none.key"], "argument --key-file: '{t}/none.key': no such file"),
    (["nonsense"], "invalid choice"),
    (["fly", "--connect", UDP, "--shape", "polygon:nan,3"], "expected finite numbers after ':'"),
    (["fly", "--connect", UDP, "--shape", "block:1e9,10"], "a block may have at most 254 followers"),
    (["fly", "--connect", UDP, "--shape", "swarm:inf,10"], "expected finite numbers after ':'"),
    (["sim", "--home", "47,8,1e300"], "argument --home: expected LAT,LON,ALT_AMSL_M"),
    (["sim", "--speed", "1e300"], "argument --speed: must be a time scale from 0.1 to 50"),
    (["sim", "--gcs-port-base", "65530", "--vehicles", "10"], "--gcs-port-base 65530: 10 vehicles would need ports up to 65539"),
    (["sim", "--api-remote-base", "65535", "--vehicles", "2"], "--api-remote-base 65535: 2 vehicles"),
    (["fly", "--connect", UDP, "--origin", "47,8,1e300"], "argument --origin: expected LAT,LON,ALT_AMSL_M"),
    (["plan", "--out", "{t}/p", "--nz", "1000000"], "--nz sizes a --heightmap's grid"),
    (["plan", "--out", "{t}/p", "--heightmap", "{t}/ground.npy", "--cell-m", "15", "--nz", "1000000", "--start", "1,1,5",
      "--goal", "10,10,5"], "20 x 20 x 1000000 = 400,000,000 cells, more than 200,000,000"),
    (["plan", "--out", "{t}/p", "--cell-m", "3"], "--cell-m sizes the cells of a --heightmap or a --dem"),
    (["plan", "--out", "{t}/p", "--centre", "47,8"], "--centre places the DEM's grid: it needs --dem"),
    (["fly", "--connect", UDP, "--size-m", "500"], "--size-m places the DEM's grid: it needs --dem"),
    (["plan", "--out", "{t}/p", "--grid", "{t}/other.npz", "--heightmap", "{t}/ground.npy", "--start", "1,1,5",
      "--goal", "10,10,5"], "give one terrain: --grid or --heightmap, not both"),
    (["plan", "--out", "{t}/p", "--grid", "{t}/truncated.npz", "--start", "1,1,5", "--goal", "10,10,5"],
     "truncated.npz: not a grid.npz (a damaged or truncated archive"),
    (["plan", "--out", "{t}/p", "--grid", "{t}/other.npz", "--start", "1,1,5", "--goal", "10,10,5"],
     "other.npz: not a grid.npz of fm2gcs plan: no cell_m, occupancy, origin_enu_m"),
    (["plan", "--out", "{t}/p", "--grid", "{t}/ground.npy", "--start", "1,1,5", "--goal", "10,10,5"],
     "ground.npy: not a grid.npz (one array"),
    (["plan", "--out", "{t}/p", "--heightmap", "{t}/other.npz", "--cell-m", "15", "--nz", "40", "--start", "1,1,5",
      "--goal", "10,10,5"], "other.npz: an archive of arrays (.npz), not one heightmap"),
    (["plan", "--out", "{t}/p", "--heightmap", "{t}/bool.npy", "--cell-m", "15", "--nz", "40", "--start", "1,1,5",
      "--goal", "10,10,5"], "heightmap must hold real numbers (metres), got bool"),
    (["plan", "--out", "{t}/p", "--heightmap", "{t}/complex.npy", "--cell-m", "15", "--nz", "40", "--start", "1,1,5",
      "--goal", "10,10,5"], "heightmap must hold real numbers (metres), got complex128"),
    (["plan", "--out", "{t}/p", "--alpha", "1e-300"], "argument --alpha: must be from 0.01 to 100"),
    (["plan", "--out", "{t}/p", "--saturation-m", "1e-300"], "saturation distance 1e-300 m is less than one cell (15 m)"),
    (["mission", "upload", "{t}/binary.plan", "--to", UDP], "binary.plan: byte 0x80 at offset 128 is not UTF-8 text: this is no plan"),
    (["fly", "--connect", UDP, "--events", "{t}/binary.plan"], "is not UTF-8 text: this is no events file"),
    (["serve", "--config", "{t}/binary.plan"], "is not UTF-8 text: this is no configuration"),
    (["serve", "--config", "{t}/password_missing.toml"], "broker.password_file: '/no/such/password': no such file"),
    (["serve", "--fleet", "a", "--broker-tls-ca-file", "{t}/binary.plan"], "broker.tls_ca_file: '{t}/binary.plan' holds no "
                                                                            "certificate authority"),
    (["worker", "--fleet", "a", "--broker-tls-ca-file", "{t}/text.txt"], "holds no certificate authority"),
    # the service's ground for flights to a place: checked at start, not at the first flight
    (["serve", "--fleet", "a", "--dem", "{t}/text.txt"], "text.txt: cannot read as a DEM"),
    (["serve", "--fleet", "a", "--dem", "{t}/fifo.plan"], "argument --dem: '{t}/fifo.plan' is not a regular file"),
    (["serve", "--fleet", "a", "--zones", "{t}/text.txt"], "text.txt"),
    (["serve", "--fleet", "a", "--zones", "{t}/items1.plan"], "items1.plan"),
    (["serve", "--config", "{t}/dem_missing.toml"], "dem: '/no/such/dem.tif': no such file"),
    (["serve", "--fleet", "a", "--cell-m", "0.5"], "map_cell_m: Input should be greater than or equal to 2"),
]


@pytest.mark.parametrize("args, why", TABLE, ids=[" ".join(a)[:60] for a, _ in TABLE])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, why):
    _files(tmp_path)
    assert_refused(tmp_path, args, why)


def assert_refused(tmp_path, args, why) -> None:
    """``fm2gcs ARGS`` ({t}: ``tmp_path``) answers one line holding ``why``, exit 2, and writes nothing."""
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = [a.replace("{t}", str(tmp_path)) for a in args]
    run = subprocess.run([sys.executable, "-m", "gcs.cli", *argv], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path)
    err = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(err) == 1, run.stderr[-2000:]
    assert why.replace("{t}", str(tmp_path)) in err[0] and "Traceback" not in run.stderr, err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written, no run folder
