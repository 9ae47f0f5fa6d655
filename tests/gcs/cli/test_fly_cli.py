"""``fm2gcs fly`` as a user runs it: the simulator (``fm2gcs sim``) in one process, the ground station
in another, real UDP between them; offboard and mission modes, and Ctrl-C in the middle of a flight."""

import json
import signal
import subprocess
import sys
import time

import pytest

from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start
from gcs.jobs.flights import plan_case
from tests.gcs.conftest import sim_process
from tests.processes import Started
from tests.sim.conftest import as_sim_args, fast_descent_args, free_udp_port, offboard_loss_after_a_wall_second

SHORT_GOAL = (48, 40, 26)
SPEED = 10.0


def _start_sim_three(*extra: str):
    """Three simulated vehicles on the ground under the Case 2 start, all sending to one GCS port: (process,
    the ground station's URL)."""
    home = homes_under_start(plan_case("case2", SHORT_GOAL), DEFAULT_ORIGIN)[0]
    gcs_port = free_udp_port()
    proc = sim_process("--vehicles", "3", "--speed", str(SPEED), "--preflight-s", "0.5", *fast_descent_args(),
                       *as_sim_args(offboard_loss_after_a_wall_second(SPEED)),
                       "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_amsl_m}", "--spacing", "5",
                       "--gcs-port-base", "0", "--gcs-remote", str(gcs_port),
                       "--no-api-link", *extra)
    return proc, f"udpin://127.0.0.1:{gcs_port}"


@pytest.fixture
def sim_three(request):
    """:func:`_start_sim_three` with the test's ``sim_args`` mark's options, stopped after the test."""
    mark = request.node.get_closest_marker("sim_args")
    proc, url = _start_sim_three(*(mark.args if mark else ()))
    yield url
    proc.terminate()
    proc.wait(timeout=10)


def log_text(out) -> str:
    """The run folder's log."""
    return (out / "run.log").read_text()


def _fly_args(url, out, *extra):
    return [sys.executable, "-m", "gcs.cli.main", "fly", "--connect", url, "--goal", ",".join(map(str, SHORT_GOAL)),
            "--speed", str(SPEED), "--rate", "60", "--out", str(out), *extra]


#: PX4 main of 2025-07 sends MISSION_CURRENT without mission_state and denies MISSION_START (and refuses the
#: switch to Mission) until its navigator has checked the new mission: the mission flight has one such vehicle,
#: which the ground station cannot wait for (it says no state) and asks again while it refuses (the others
#: say NOT_STARTED). Whether it refuses at all depends on how soon the start follows the upload (the simulator
#: checks in 0.5 s of its time): the retry itself is tests/gcs/flight/test_mission_start.py's.
SILENT_MISSION_STATE = pytest.mark.sim_args("--fault", "2:vehicle:silent_mission_state=1")


@pytest.mark.parametrize("mode", ["offboard", pytest.param("mission", marks=SILENT_MISSION_STATE)])
def test_fly_flies_the_formation_and_lands(sim_three, tmp_path, mode):
    out = tmp_path / mode
    run = subprocess.run(_fly_args(sim_three, out, "--mode", mode), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "Traceback" not in run.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] is None and s["all_landed_disarmed"]
    assert s["max_tracking_error_cells"] <= 1.0
    assert s["min_separation_m"] >= 30.0
    assert s["min_height_above_terrain_m"] > 0
    assert s["samples"] > 10
    for name in ("flight.tlog", "tracks.png", "waypoints_follower_2.plan", "summary.txt"):
        assert (out / name).stat().st_size > 0, name
    if mode == "mission":
        assert "starting the missions together" in run.stdout
        # each mission ends in its NAV_LAND, which PX4 flies in Mission mode: the descent is not the plan's
        assert s["end_states"] == ["landed and disarmed"] * 3
    # the run folder holds the full log of the run, each record with its logger
    log = log_text(out)
    assert "INFO gcs." in log and "landing at the goal" in log
    # from the planning on, though the run folder is made only once the preflight has passed
    assert log.index("planned ") < log.index("streams (Hz of its time)") < log.index("preflight passed")


def test_ctrl_c_holds_lands_and_reports(sim_three, tmp_path):
    out = tmp_path / "interrupted"
    proc = Started(_fly_args(sim_three, out))
    proc.started("spreading out to the starts", 60, "the flight")
    time.sleep(2.0)  # in the air, on the way to the start
    assert proc.stop(180, signal.SIGINT) == 130, proc.tail()
    assert "Traceback" not in proc.stderr_text
    assert "ABORT: cancelled (Ctrl-C): holding, then land" in proc.stdout_text
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] == "cancelled (Ctrl-C)"
    assert s["all_landed_disarmed"]  # every vehicle was seen landed and disarmed before the command exited
    for sysid in (1, 2, 3):  # and the vehicles themselves say so, to another ground station
        st = subprocess.run([sys.executable, "-m", "gcs.cli.main", "status", sim_three, "--sysid", str(sysid),
                             "--duration", "1.0"], capture_output=True, text=True, timeout=60)
        assert st.returncode == 0, st.stderr
        assert "disarmed" in st.stdout and "landed ON_GROUND" in st.stdout, st.stdout


def test_fly_to_a_place_from_where_the_vehicles_stand_all_at_one_home(tmp_path):
    """``fly --goal LAT,LON,AGL`` with no map: the start over the leader's home, flat ground at its altitude
    (PX4 SITL's ground), three vehicles standing at one spot, fanning out low to under their starts."""
    gcs_port = free_udp_port()
    sim = sim_process("--vehicles", "3", "--spacing", "0", "--speed", str(SPEED), "--preflight-s", "0.5",
                      *fast_descent_args(), *as_sim_args(offboard_loss_after_a_wall_second(SPEED)),
                      "--gcs-port-base", "0", "--gcs-remote", str(gcs_port),
                      "--no-api-link")
    out = tmp_path / "place"
    try:
        run = subprocess.run([sys.executable, "-m", "gcs.cli.main", "fly", "--connect", f"udpin://127.0.0.1:{gcs_port}",
                              "--goal", "47.3977,8.5490,30", "--speed", str(SPEED), "--rate", "60", "--out", str(out)],
                             capture_output=True, text=True, timeout=300)
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "start: over vehicle 1's home (47.397742, 8.545594), 30 m above the ground" in run.stdout
    assert "ground: flat at vehicle 1's home altitude, 488.0 m AMSL" in run.stdout
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] is None and s["all_landed_disarmed"] and s["min_separation_m"] >= 30.0
    assert s["max_tracking_error_cells"] <= 1.0
