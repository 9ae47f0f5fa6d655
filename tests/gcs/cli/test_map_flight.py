"""The real-terrain scenario of the README, as a user runs it: over the Zurich DEM near PX4 SITL's default
home, a no-fly zone on the direct route, a triangle at flight level 3. ``fm2gcs plan`` and ``fm2gcs fly``
(against ``fm2gcs sim --dem`` at that home, in its own process) go around the zone, checked from the
files (path.csv, flight.tlog read with pymavlink) and by downloading the vehicle's fence afterwards."""

import json
import subprocess
import sys

import numpy as np
import shapely
from pymavlink import mavutil

from gcs.maps.zones import load_zones
from tests.gcs.conftest import sim_process
from tests.gcs.maps.test_dem import DATA, ZURICH
from tests.sim.conftest import as_sim_args, free_udp_port, offboard_loss_after_a_wall_second

NOFLY = DATA / "zurich_nofly.geojson"
ROUTE = ["--dem", str(ZURICH), "--zones", str(NOFLY), "--start", "47.3977,8.5456,40", "--goal", "47.3977,8.5640,40",
         "--margin-m", "500", "--shape", "triangle:30,60", "--flight-level", "3"]
# Asked of the simulator; on a busy machine it runs slower, and the ground station follows its clock
# (gcs.vehicles.clock): before that, 12x left the tracking bound with a second flight on the other core.
SPEED = 12.0


def _zone() -> shapely.Polygon:
    (z,) = load_zones(NOFLY)
    return shapely.Polygon([(lon, lat) for lat, lon in z.outline])


def _fm2gcs(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *args], capture_output=True, text=True, timeout=timeout)


def _zurich_sim():
    """(the GCS port, ``fm2gcs sim``): three vehicles 30 m apart from PX4 SITL's home, on the DEM's ground, their
    offboard loss after a wall second (1 s of the vehicles' time was 83 ms of wall time at 12x: beside
    stress-ng one setpoint gap passed it, and the flight ended in vehicle 1's RETURN)."""
    gcs_port = free_udp_port()
    return gcs_port, sim_process("--vehicles", "3", "--home", "47.397742,8.545594,0", "--spacing", "30", "--dem",
                                 str(ZURICH), "--speed", str(SPEED), "--preflight-s", "0.5", "--gcs-port-base",
                                 "0", "--gcs-remote", str(gcs_port), "--no-api-link",
                                 *as_sim_args(offboard_loss_after_a_wall_second(SPEED)))


def test_plan_goes_around_the_zone_over_the_real_ground(tmp_path):
    run = _fm2gcs("plan", *ROUTE, "--out", str(tmp_path / "plan"))
    assert run.returncode == 0, run.stderr
    rows = np.loadtxt(tmp_path / "plan" / "path.csv", delimiter=",", skiprows=1)
    assert not shapely.LineString(rows[:, [7, 6]]).intersects(_zone())
    for name in ("leader.plan", "follower_2.plan", "plan.kml", "plan.geojson", "map.png", "profile.png"):
        assert (tmp_path / "plan" / name).stat().st_size > 0
    level = json.loads((tmp_path / "plan" / "metrics.json").read_text())["level"]
    assert level["level_cells"] == 3 and level["share_within_1_whole"] >= 0.9  # the leader holds its level
    doc = json.loads((tmp_path / "plan" / "plan.geojson").read_text())
    tracks = [shapely.geometry.shape(f["geometry"]) for f in doc["features"] if f["properties"]["role"] == "track"]
    assert len(tracks) == 3 and not any(t.intersects(_zone()) for t in tracks)


def test_fly_goes_around_the_zone_holds_the_level_and_leaves_the_fence_on_each_vehicle(tmp_path):
    gcs_port, sim = _zurich_sim()
    try:
        out = tmp_path / "fly"
        run = _fm2gcs("fly", "--connect", f"udpin://127.0.0.1:{gcs_port}", *ROUTE, "--speed", str(SPEED), "--rate", "60",
                      "--out", str(out), timeout=400)
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
        assert "geofence of 4 items uploaded to and verified on vehicles [1, 2, 3]" in run.stdout
        assert "inside it: ok" in run.stdout and (out / "map.png").stat().st_size > 0
        s = json.loads((out / "summary.json").read_text())
        assert s["all_landed_disarmed"] and s["aborted"] is None
        # from the log the vehicles wrote, read by pymavlink: no position in the zone, high over the ground
        log = mavutil.mavlink_connection(str(out / "flight.tlog"))
        pts = []
        while (m := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
            pts.append((m.lon / 1e7, m.lat / 1e7, m.relative_alt / 1000))
        pts = np.array(pts)
        assert len(pts) > 1000
        assert not shapely.contains_xy(_zone(), pts[:, 0], pts[:, 1]).any()
        assert s["min_height_above_terrain_m"] > 10.0
        # the vehicle keeps the fence it was given: downloaded as a user would, into a .plan
        back = tmp_path / "vehicle1.plan"
        dl = _fm2gcs("mission", "download", str(back), "--from", f"udpin://127.0.0.1:{gcs_port}", "--sysid", "1",
                     timeout=60)
        assert dl.returncode == 0, dl.stderr
        (poly,) = json.loads(back.read_text())["geoFence"]["polygons"]
        assert poly["inclusion"] is False
        assert shapely.Polygon([(lon, lat) for lat, lon in poly["polygon"]]).equals_exact(_zone(), 1e-6)
    finally:
        sim.stop(30)


def test_a_fence_the_plan_does_not_know_holds_the_vehicle_and_the_flight_ends_with_everyone_down(tmp_path):
    """PX4's geofence as the last line: an inclusion fence of 300 m about the home uploaded to the vehicles
    (fm2gcs mission upload) but not given to the plan, whose goal lies 1.4 km east: the first vehicle to
    leave it holds (GF_ACTION 2, PX4's default), the ground station sees it leave offboard, aborts, and
    lands everyone."""
    from gcs.files.qgc_plan import Plan, save_plan
    from gcs.maps.zone_grid import fence_items
    from gcs.maps.zones import Zone, ZoneKind

    fence, _ = fence_items([Zone("home circle", ZoneKind.INCLUSION, centre=(47.397742, 8.545594), radius_m=300.0)])
    save_plan(Plan([], fence, [], None), tmp_path / "fence.plan")
    gcs_port, sim = _zurich_sim()
    try:
        url = f"udpin://127.0.0.1:{gcs_port}"
        for sysid in (1, 2, 3):
            up = _fm2gcs("mission", "upload", str(tmp_path / "fence.plan"), "--to", url, "--sysid", str(sysid),
                         timeout=60)
            assert up.returncode == 0, up.stderr
        blind = [a for a in ROUTE if a not in ("--zones", str(NOFLY))]
        out = tmp_path / "fly"
        run = _fm2gcs("fly", "--connect", url, *blind, "--speed", str(SPEED), "--rate", "60", "--out", str(out),
                      timeout=400)
        assert run.returncode == 1, run.stdout[-3000:] + run.stderr[-2000:]
        s = json.loads((out / "summary.json").read_text())
        assert "left offboard (now HOLD)" in s["aborted"] and s["all_landed_disarmed"], s
        log = mavutil.mavlink_connection(str(out / "flight.tlog"))
        texts = []
        while (m := log.recv_match(type="STATUSTEXT")) is not None:
            texts.append(m.text)
        assert any(t.startswith("Geofence breached: inclusion zone 0") for t in texts)
    finally:
        sim.stop(30)
