"""Replanning in flight, end to end: the simulator in its own process, ``fm2gcs fly --events`` in another,
every check made from the flight's tlog (what the vehicles reported and the setpoints they were sent),
not from the ground station's own bookkeeping."""

import json
import subprocess
import sys

import numpy as np
import pytest

from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start
from gcs.jobs.flights import plan_case
from gcs.protocol.geo import EnuFrame
from gcs.vehicles.tlog import read_tlog
from tests.gcs.conftest import sim_process
from tests.sim.conftest import as_sim_args, fast_descent_args, free_udp_port, offboard_loss_after_a_wall_second

GOAL = (60, 40, 26)
NEW_GOAL = [58, 30, 28]
SPEED = 10.0
ZONE_RADIUS_M = 30.0


@pytest.fixture(scope="module")
def plan():
    return plan_case("case1", GOAL)


def _sim(plan, *faults):
    """Three vehicles under the start. COM_OF_LOSS_T scaled with the speed, as the service's flight tests have it:
    PX4's 1 s is the vehicles' time, 0.1 s of wall time at 10x, and a replan's blending on a loaded machine
    (seen under stress-ng beside the suite) once let a setpoint gap pass that; a real vehicle gives the ground
    station 1 s of wall time, and so does this one. Offboard loss itself: tests/sim/test_pymavlink_client.py."""
    home = homes_under_start(plan, DEFAULT_ORIGIN)[0]
    port = free_udp_port()
    proc = sim_process("--vehicles", "3", "--speed", str(SPEED), "--preflight-s", "0.5", *fast_descent_args(),
                       "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_amsl_m}", "--spacing", "5",
                       *as_sim_args(offboard_loss_after_a_wall_second(SPEED)),
                       "--gcs-port-base", "0", "--gcs-remote", str(port),
                       "--no-api-link",
                       *[x for f in faults for x in ("--fault", f)])
    return proc, f"udpin://127.0.0.1:{port}"


def _fly(url, out, *extra):
    o = DEFAULT_ORIGIN
    return subprocess.run([sys.executable, "-m", "gcs.cli", "fly", "--connect", url, "--case", "case1",
                           "--goal", ",".join(map(str, GOAL)), "--origin", f"{o.lat_deg},{o.lon_deg},{o.alt_amsl_m}",
                           "--speed", str(SPEED), "--rate", "60", "--out", str(out), *extra],
                          capture_output=True, text=True, timeout=400)


def _positions(tlog):
    """{sysid: (N, 2) lon, lat} of every GLOBAL_POSITION_INT the vehicles sent while airborne."""
    out: dict[int, list] = {}
    for _, m in read_tlog(tlog):
        if m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 3000:
            out.setdefault(m.get_srcSystem(), []).append((m.lon / 1e7, m.lat / 1e7))
    return {k: np.array(v) for k, v in out.items()}


def _setpoints(tlog):
    """{sysid: (t wall s (N,), position (N, 3), velocity (N, 3))} of the offboard setpoints sent, timed by their
    own time_boot_ms (the moment each was computed; the log's stamp is when it was written)."""
    out: dict[int, list] = {}
    for _, m in read_tlog(tlog):
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            out.setdefault(m.target_system, []).append((m.time_boot_ms / 1000, m.x, m.y, m.z, m.vx, m.vy, m.vz))
    return {k: (np.array(v)[:, 0], np.array(v)[:, 1:4], np.array(v)[:, 4:7]) for k, v in out.items()}


def test_a_zone_dropped_just_ahead_is_never_entered_and_a_new_goal_turns_the_formation(plan, tmp_path):
    frame = EnuFrame(DEFAULT_ORIGIN)
    # the zone appears 80 m ahead of the leader (its clearance 25 m ahead), sooner than a replan can take it
    # round at 10x: everyone holds first
    lead = plan.trajectories[0]
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(lead.position_enu_m, axis=0), axis=1))]
    ahead = lead.position_enu_m[np.searchsorted(arc, np.interp(20.0, lead.t_s, arc) + 80.0)]
    lat, lon, _ = frame.to_geodetic(ahead)
    events = {"events": [
        {"at_s": 20, "zone": {"type": "Feature", "properties": {"name": "fire", "radius_m": ZONE_RADIUS_M},
                              "geometry": {"type": "Point", "coordinates": [lon, lat]}}},
        {"at_s": 60, "goal": NEW_GOAL}]}
    (tmp_path / "events.json").write_text(json.dumps(events))
    sim, url = _sim(plan)
    try:
        run = _fly(url, tmp_path / "out", "--events", str(tmp_path / "events.json"))
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    out = tmp_path / "out"
    replans = json.loads((out / "replans.json").read_text())
    # (on a loaded machine the goal may come while the zone's whole route is still being planned: one replan
    # then takes both)
    assert replans[0]["cause"] == "zone fire" and replans[0]["held"], replans  # the latency: fm2gcs bench replan
    assert replans[-1]["cause"].endswith(f"new goal {tuple(NEW_GOAL)}") and len(replans) == 2, replans
    # the zone: no reported position inside it (a circle of the radius about its centre, on the Earth)
    pos = _positions(out / "flight.tlog")
    assert sorted(pos) == [1, 2, 3] and all(len(p) > 100 for p in pos.values())
    m_per_deg = np.array([111_320.0 * np.cos(np.radians(lat)), 110_540.0])
    for sysid, p in pos.items():
        d = np.linalg.norm((p - [lon, lat]) * m_per_deg, axis=1)
        assert d.min() > ZONE_RADIUS_M, f"vehicle {sysid} came {d.min():.0f} m from the zone's centre"
    # the new goal: the leader landed by it (15 m cells), not by the old one
    new_goal = plan.grid.index_to_enu(NEW_GOAL)
    landed = frame.from_geodetic(np.array([[*reversed(pos[1][-1]), 0.0]]))[0]
    assert np.linalg.norm(landed[:2] - new_goal[:2]) < 30.0, landed
    # the setpoints: no jump at the switches, in position or velocity, beyond the vehicles' limits
    lim = plan.params.limits
    for sysid, (t, p, v) in _setpoints(out / "flight.tlog").items():
        dt = np.diff(t) * SPEED  # the vehicles' seconds between two setpoints
        ok = dt >= 0.1  # time_boot_ms counts whole milliseconds: two setpoints 2 ms apart are timed +-50 %
        speed = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)[ok] / dt[ok]
        accel = np.linalg.norm(np.diff(v[:, :2], axis=0), axis=1)[ok] / dt[ok]
        assert speed.max() <= lim.max_speed_mps * 1.05, (sysid, speed.max())
        assert accel.max() <= lim.max_accel_mps2 * 1.1, (sysid, accel.max())
    summary = (out / "summary.txt").read_text()
    assert "replan at" in summary and "aborted" not in summary


def test_a_follower_cut_off_leaves_the_other_two_flying_to_the_goal(plan, tmp_path):
    sim, url = _sim(plan, "2:gcs:cut_after_arming_s=215")
    try:
        run = _fly(url, tmp_path / "out", "--on-lost", "reform", "--lost-link-wait-s", "30")
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    assert run.returncode == 3, run.stdout[-3000:] + run.stderr[-3000:]  # one vehicle left in its failsafe
    out = tmp_path / "out"
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] is None and s["end_states"][:2] == ["landed and disarmed"] * 2, s
    assert s["end_states"][2].startswith("link lost: left to its own failsafe"), s["end_states"]
    replans = json.loads((out / "replans.json").read_text())
    assert len(replans) == 1 and replans[0]["cause"] == "follower 2 lost: link lost" and replans[0]["vehicles"] == [1, 2]
    pos = _positions(out / "flight.tlog")
    frame = EnuFrame(DEFAULT_ORIGIN)
    goal = plan.grid.index_to_enu(GOAL)
    end = {sysid: frame.from_geodetic(np.array([[*reversed(pos[sysid][-1]), 0.0]]))[0] for sysid in (1, 2)}
    # both flew on to the goal, in a two-vehicle shape: the leader at it, follower 1 at its place about it
    cell = plan.grid.cell_m
    f, lat = plan.params.shape.offsets_cells[0, :2] * cell  # forward and left; the left one scaled by B in [1, 2]
    apart = float(np.linalg.norm(end[2][:2] - end[1][:2]))
    assert np.linalg.norm(end[1][:2] - goal[:2]) < 2 * cell, end[1]
    assert np.hypot(f, lat) - 2 * cell < apart < np.hypot(f, 2 * lat) + 2 * cell, (end, f, lat)
    # and vehicle 3, cut off, was kept clear of: nobody came within the safe distance of where it was last heard
    last3 = frame.from_geodetic(np.array([[*reversed(pos[3][-1]), 0.0]]))[0]
    for sysid in (1, 2):
        e = frame.from_geodetic(np.c_[pos[sysid][:, ::-1], np.zeros(len(pos[sysid]))])
        after = e[len(e) // 2:]  # the second half of the flight: after the cut
        assert np.linalg.norm(after[:, :2] - last3[:2], axis=1).min() >= plan.params.safe_distance_cells * cell * 0.9
