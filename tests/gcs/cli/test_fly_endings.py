"""Every way out of ``fm2gcs fly`` leaves every vehicle down, or in its own failsafe and named so:
the simulator (``fm2gcs sim``) in one process, the ground station in another, a second ground
station (``fm2gcs status``) checking the end state; and refusals before anything arms."""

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
from tests.sim.conftest import fast_descent_args, free_udp_port

SHORT_GOAL = (48, 40, 26)
SPEED = 10.0


def _sim(*faults: str, spacing: float = 5.0, home=None, params=()):
    home = home or homes_under_start(plan_case("case2", SHORT_GOAL), DEFAULT_ORIGIN)[0]
    gcs_port = free_udp_port()
    extra = [x for f in faults for x in ("--fault", f)] + [x for p in params for x in ("--param", p)]
    proc = sim_process("--vehicles", "3", "--speed", str(SPEED), "--preflight-s", "0.5", *fast_descent_args(),
                       "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_amsl_m}", "--spacing", str(spacing),
                       "--gcs-port-base", "0", "--gcs-remote", str(gcs_port),
                       "--no-api-link", *extra)
    return proc, f"udpin://127.0.0.1:{gcs_port}"


@pytest.fixture
def sim_factory():
    procs = []

    def start(*faults, **kw):
        proc, url = _sim(*faults, **kw)
        procs.append(proc)
        return url

    yield start
    for p in procs:
        p.terminate()
        p.wait(timeout=10)


def _fly(url, out, *extra):
    return [sys.executable, "-m", "gcs.cli", "fly", "--connect", url, "--goal", ",".join(map(str, SHORT_GOAL)),
            "--speed", str(SPEED), "--rate", "60", "--out", str(out), *extra]


def _aborted_flight(url, out, *extra, timeout=240):
    """Run ``fm2gcs fly`` to its end, expect exit 1 (aborted), return (run, summary.json)."""
    run = subprocess.run(_fly(url, out, *extra), capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 1, run.stdout[-2000:] + run.stderr[-2000:]
    return run, json.loads((out / "summary.json").read_text())


def _status(url, sysid):
    st = subprocess.run([sys.executable, "-m", "gcs.cli", "status", url, "--sysid", str(sysid), "--duration", "1.0"],
                        capture_output=True, text=True, timeout=60)
    assert st.returncode == 0, st.stderr
    return st.stdout


def _assert_all_down(url, sysids=(1, 2, 3)):
    for sysid in sysids:  # the vehicles themselves say so, to another ground station
        text = _status(url, sysid)
        assert "disarmed" in text and "landed ON_GROUND" in text, text


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_holds_lands_and_reports(sim_factory, tmp_path, sig, code):
    url = sim_factory()
    out = tmp_path / sig.name
    proc = Started(_fly(url, out))
    proc.started("spreading out to the starts", 60, "the flight")
    time.sleep(3.0)  # in the air, on the transfer
    # SIGTERM: what a service manager or `timeout` sends; SIGHUP: a closed terminal
    assert proc.stop(240, sig) == code, proc.tail()
    assert "Traceback" not in proc.stderr_text
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] == f"cancelled ({sig.name})" and s["all_landed_disarmed"], s
    assert s["samples"] > 0 and s["max_tracking_error_m"] is None  # what was flown, no placeholder figures
    _assert_all_down(url)


def test_a_refused_arm_disarms_the_others(sim_factory, tmp_path):
    url = sim_factory("1:vehicle:deny_arm=1")
    _, s = _aborted_flight(url, tmp_path / "deny")
    assert "vehicle 2 did not arm" in s["aborted"] and "TEMPORARILY_REJECTED" in s["aborted"], s["aborted"]
    assert s["all_landed_disarmed"] and s["end_states"] == ["landed and disarmed"] * 3
    _assert_all_down(url)


def test_a_take_off_that_does_not_climb_ends_the_flight(sim_factory, tmp_path):
    url = sim_factory("2:vehicle:no_climb=1")
    out = tmp_path / "noclimb"
    _, s = _aborted_flight(url, out, "--mode", "mission")
    assert "vehicle 3 did not climb" in s["aborted"] and "Landing detected" in s["aborted"], s["aborted"]
    assert s["all_landed_disarmed"], s["end_states"]
    assert s["max_tracking_error_m"] is None and "not measured" in (out / "summary.txt").read_text()
    _assert_all_down(url)


def test_a_link_lost_for_good_is_commanded_down_then_named_with_exit_3(sim_factory, tmp_path):
    url = sim_factory("2:gcs:cut_after_arming_s=25")
    run = subprocess.run(_fly(url, tmp_path / "cut", "--lost-link-wait-s", "60"), capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 3, run.stdout[-2000:] + run.stderr[-2000:]  # a vehicle left: not a plain abort
    s = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert s["aborted"] == "link to vehicle 3 lost", s["aborted"]
    assert s["end_states"][:2] == ["landed and disarmed"] * 2
    assert s["end_states"][2].startswith("link lost: left to its own failsafe (last seen ARMED"), s["end_states"]
    assert not s["all_landed_disarmed"]
    assert "follower 2: link lost" in run.stdout
    log = (tmp_path / "cut" / "run.log").read_text()
    assert "vehicle 3: link lost; sending land with back-off" in log
    _assert_all_down(url, (1, 2))


@pytest.mark.parametrize("cut_s, action, px4", [
    (10.0, 0, "RETURN"),   # COM_OBL_RC_ACT 0 (position) without RC: PX4 returns
    (30.0, 4, "LAND"),
    (120.0, 5, "HOLD"),    # hovers where the stream stopped until someone brings it down
])
def test_a_cut_link_that_comes_back_ends_with_everyone_down(sim_factory, tmp_path, cut_s, action, px4):
    url = sim_factory(f"2:gcs:cut_after_arming_s=25,cut_for_s={cut_s}", params=(f"COM_OBL_RC_ACT={action}",))
    out = tmp_path / px4
    run = subprocess.run(_fly(url, out), capture_output=True, text=True, timeout=300)
    assert run.returncode in (0, 1), run.stdout[-2000:] + run.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["all_landed_disarmed"] and s["end_states"] == ["landed and disarmed"] * 3, s
    if cut_s > 3.0 * SPEED:  # longer than the ground station's 3 s (wall) of silence: lost, then heard again
        assert s["aborted"] == "link to vehicle 3 lost", s["aborted"]
        assert "vehicle 3: heard again" in (out / "run.log").read_text()
    _assert_all_down(url)


@pytest.mark.parametrize("origin, why", [
    ("47.3600,8.5000,0", "from its home (at most 1000 m"),              # the plan 2-3 km away
    (None, "from the map's ground there"),                              # anchored, but a home 60 m up a roof
])
def test_preflight_refuses_before_anything_arms_or_is_written(sim_factory, tmp_path, origin, why):
    if origin is None:  # the vehicles 45 m below the map's ground, except the anchor: the others are refused
        base = homes_under_start(plan_case("case2", SHORT_GOAL), DEFAULT_ORIGIN)[0]
        url = sim_factory(spacing=40.0, home=base)
        extra = ["--anchor", "1", "--max-distance-m", "5000", "--flight-level", "7", "--heightmap", str(_cliff(tmp_path)),
                 "--cell-m", "15", "--nz", "40", "--start", "30,40,25"]
    else:
        url = sim_factory()
        extra = ["--origin", origin]
    out = tmp_path / "refused"
    run = subprocess.run(_fly(url, out, *extra), capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stdout[-2000:] + run.stderr[-2000:]
    err = run.stderr.strip().splitlines()
    assert len(err) == 1 and why in err[0] and "vehicle" in err[0], run.stderr
    assert not out.exists()
    for sysid in (1, 2, 3):
        assert "disarmed" in _status(url, sysid)


@pytest.mark.parametrize("action, name", [(6, "terminate"), (7, "disarm")])
def test_preflight_refuses_an_offboard_loss_action_that_drops_the_vehicle(sim_factory, tmp_path, action, name):
    url = sim_factory(params=(f"COM_OBL_RC_ACT={action}",))
    out = tmp_path / "refused"
    run = subprocess.run(_fly(url, out), capture_output=True, text=True, timeout=120)
    err = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(err) == 1, run.stderr
    assert f"vehicle 1: COM_OBL_RC_ACT = {action} ({name}) would drop it out of the sky" in err[0]
    assert not out.exists() and "disarmed" in _status(url, 1)


def _cliff(tmp_path):
    """A heightmap whose ground rises 45 m from two cells east of the start column: homes there stand below it."""
    import numpy as np

    from planner.scenarios import paper_scenario

    g = paper_scenario().grid
    h = (g.surface.astype(float) + 1.0) * g.cell_m
    h[32:40, 35:46] += 45.0
    path = tmp_path / "cliff.npy"
    np.save(path, h)
    return path


_BUGGY_WATCH = """
import sys
import gcs.flight.offboard_flight as flight
calls = [0]
real = flight.check_sample
def check_sample(*a, **kw):  # a bug of ours, in the middle of the transfer
    calls[0] += 1
    if calls[0] == 150:
        raise ZeroDivisionError("injected bug in the watch")
    return real(*a, **kw)
flight.check_sample = check_sample
from gcs.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def test_an_exception_in_our_own_code_is_logged_and_lands_everyone(sim_factory, tmp_path):
    url = sim_factory()
    out = tmp_path / "bug"
    argv = _fly(url, out)
    run = subprocess.run([sys.executable, "-c", _BUGGY_WATCH, *argv[3:]], capture_output=True, text=True, timeout=240)
    assert run.returncode == 1, run.stdout[-2000:] + run.stderr[-2000:]
    assert "Traceback" not in run.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] == "internal error: ZeroDivisionError: injected bug in the watch", s["aborted"]
    assert s["all_landed_disarmed"] and s["samples"] > 0, s
    log = (out / "run.log").read_text()
    assert "Traceback" in log and "injected bug in the watch" in log and "check_sample" in log
    _assert_all_down(url)


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_second_signal_says_what_the_safe_end_waits_for_and_lets_it_finish(sim_factory, tmp_path, sig, code):
    url = sim_factory()
    out = tmp_path / f"twice-{sig.name}"
    proc = Started(_fly(url, out))
    proc.started("spreading out to the starts", 60, "the flight")
    time.sleep(3.0)
    proc.send_signal(sig)
    assert proc.wait_for_line("ABORT", 30) is not None, proc.tail()
    time.sleep(0.5)
    proc.send_signal(sig)  # an operator presses Ctrl-C again when the flight does not stop at once
    line = proc.wait_for_line("still bringing the vehicles down", 30)
    assert line is not None and "vehicle 1 (" in line, proc.tail()
    assert proc.finish(240) == code, proc.tail()
    assert "Traceback" not in proc.stderr_text
    s = json.loads((out / "summary.json").read_text())
    assert s["all_landed_disarmed"] and s["end_states"] == ["landed and disarmed"] * 3, s
    _assert_all_down(url)


def test_a_third_signal_in_quick_succession_lands_them_once_more_names_them_and_exits_3(sim_factory, tmp_path):
    url = sim_factory()
    out = tmp_path / "thrice"
    proc = Started(_fly(url, out))
    proc.started("spreading out to the starts", 60, "the flight")
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait_for_line("ABORT", 30) is not None, proc.tail()
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait_for_line("still bringing the vehicles down", 30) is not None, proc.tail()
    proc.send_signal(signal.SIGTERM)
    line = proc.wait_for_line("told once more to", 30)
    assert line is not None and "vehicle 1 (" in line, proc.tail()
    assert proc.finish(60) == 3, proc.tail()  # vehicles left in the air: named, exit 3
    assert "Traceback" not in proc.stderr_text
    s = json.loads((out / "summary.json").read_text())
    assert not s["all_landed_disarmed"] and any(e.startswith("still in the air") for e in s["end_states"]), s
    # told once more before the ground station left: they come down by themselves, as another station sees
    end = time.monotonic() + 120
    while time.monotonic() < end:
        if all("disarmed" in _status(url, sid) for sid in (1, 2, 3)):
            break
        time.sleep(2.0)
    _assert_all_down(url)
