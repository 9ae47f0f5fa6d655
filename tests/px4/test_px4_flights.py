"""Every flight path on real PX4 SITL (the ``px4`` tier; see conftest.py): ``fm2gcs`` run as a user runs
it against three SIH instances, the vehicles' end checked by ``fm2gcs status`` (a second ground station)."""

import json
import signal
import subprocess
import sys
import time

import pytest

from tests.processes import Started
from tests.px4.conftest import SPEED, layout

pytestmark = pytest.mark.px4
URL = "udpin://0.0.0.0:14550"


def _fm2gcs(*args):
    return [sys.executable, "-m", "gcs.cli.main", *args]


def _all_down(sysids=(1, 2, 3)):
    for sid in sysids:
        st = subprocess.run(_fm2gcs("status", URL, "--sysid", str(sid), "--duration", "1.0"), capture_output=True,
                            text=True, timeout=60)
        assert "disarmed" in st.stdout and "landed ON_GROUND" in st.stdout, st.stdout + st.stderr


def test_mission_upload_and_download_keep_mission_fence_and_rally(px4_instances, tmp_path):
    from tests.gcs.files.test_qgc_plan import QGC_PLAN

    plan = tmp_path / "p.plan"
    plan.write_text(QGC_PLAN if isinstance(QGC_PLAN, str) else json.dumps(QGC_PLAN))
    up = subprocess.run(_fm2gcs("mission", "upload", str(plan), "--to", URL, "--sysid", "2"), capture_output=True,
                        text=True, timeout=120)
    assert up.returncode == 0 and "fence: 5 items uploaded and verified" in up.stdout, up.stdout + up.stderr
    back = tmp_path / "back.plan"
    down = subprocess.run(_fm2gcs("mission", "download", str(back), "--from", URL, "--sysid", "2"),
                          capture_output=True, text=True, timeout=120)
    assert down.returncode == 0, down.stderr
    sent, got = json.loads(plan.read_text()), json.loads(back.read_text())
    assert got["geoFence"] == sent["geoFence"] and got["rallyPoints"] == sent["rallyPoints"]
    assert len(got["mission"]["items"]) == len(sent["mission"]["items"])


#: The README's first PX4 line: fly to a place, over the flat ground PX4 SITL stands on.
README_GOAL = "47.3977,8.5510,30"


@pytest.mark.parametrize("mode", ["offboard", "mission"])
def test_fly_the_readme_line_and_land(px4_instances, tmp_path, mode):
    out = tmp_path / "run"
    run = subprocess.run(_fm2gcs("fly", "--connect", URL, "--goal", README_GOAL, "--speed", f"{SPEED:g}",
                                 "--mode", mode, "--out", str(out)), capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] is None and s["all_landed_disarmed"], s
    _all_down()


@pytest.mark.parametrize("px4_instances", [layout(20.0), layout(0.0)], ids=["20m-apart", "one-home"], indirect=True)
def test_fly_to_a_place_from_any_layout(px4_instances, tmp_path):
    """Instances 20 m apart, or all at PX4's one default home (its multi-vehicle script without homes)."""
    out = tmp_path / "run"
    run = subprocess.run(_fm2gcs("fly", "--connect", URL, "--goal", README_GOAL, "--speed", f"{SPEED:g}",
                                 "--out", str(out)), capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] is None and s["all_landed_disarmed"] and s["min_separation_m"] >= 30.0, s
    _all_down()


@pytest.mark.parametrize("sig, status, cause", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "Ctrl-C")],
                         ids=["sigterm", "ctrl-c"])
def test_a_second_signal_mid_flight_leaves_the_safe_end_to_land_everyone(px4_instances, tmp_path, sig, status, cause):
    out = tmp_path / "run"
    proc = Started(_fm2gcs("fly", "--connect", URL, "--goal", README_GOAL, "--speed", f"{SPEED:g}", "--out", str(out)))
    proc.started("spreading out to the starts", 120, "the flight")
    time.sleep(5.0)
    proc.send_signal(sig)
    assert proc.wait_for_line("ABORT", 30) is not None, proc.tail()
    time.sleep(1.0)
    proc.send_signal(sig)  # a second one: the safe end goes on, and says what it waits for
    assert proc.finish(900) == status, proc.tail()
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] == f"cancelled ({cause})" and s["end_states"] == ["landed and disarmed"] * 3, s
    _all_down()


def _zurich_homes(spacing_m: float = 30.0) -> list[tuple[float, float, float]]:
    """Three homes east of PX4's default home, each at the Zurich DEM's ground there (PX4_HOME_ALT: SIH's flat
    ground under each instance then matches the map where it stands)."""
    import numpy as np

    from gcs.maps.area import AreaSpec, bounds_lonlat
    from gcs.maps.dem import read_dem
    from tests.gcs.maps.test_dem import ZURICH

    homes = layout(spacing_m)
    pts = tuple((lat, lon) for lat, lon, _ in homes)
    dem = read_dem(ZURICH, bounds_lonlat(AreaSpec(30.0, 0.0, points=pts, margin_m=500.0)), partial=True)
    ground = dem.sample_amsl_m(np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return [(lat, lon, float(g)) for (lat, lon), g in zip(pts, ground)]


@pytest.mark.parametrize("px4_instances", [_zurich_homes()], ids=["zurich-30m"], indirect=True)
def test_fly_over_the_real_ground_around_a_zone_with_the_fence_uploaded(px4_instances, tmp_path):
    """The README's real-ground scenario on PX4: the Zurich DEM, a no-fly zone on the direct route, uploaded as
    each vehicle's geofence (PX4 keeps fence points its own way: autocontinue 0, _INT frames)."""
    import numpy as np
    import shapely
    from pymavlink import mavutil

    from tests.gcs.cli.test_map_flight import ROUTE, _zone

    out = tmp_path / "run"
    run = subprocess.run(_fm2gcs("fly", "--connect", URL, *ROUTE, "--speed", f"{SPEED:g}", "--out", str(out)),
                         capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "geofence of 4 items uploaded to and verified on vehicles [1, 2, 3]" in run.stdout, run.stdout[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] is None and s["all_landed_disarmed"], s
    log = mavutil.mavlink_connection(str(out / "flight.tlog"))
    pts = []
    while (m := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        pts.append((m.lon / 1e7, m.lat / 1e7))
    pts = np.array(pts)
    assert len(pts) > 300 and not shapely.contains_xy(_zone(), pts[:, 0], pts[:, 1]).any()
    _all_down()


def test_a_zone_appearing_on_the_route_is_flown_around(px4_instances, tmp_path):
    """An --events zone dropped on the straight route to the README's goal 20 s into the formation: replanned
    in flight, never entered, everyone landed."""
    import numpy as np

    lat, lon = 47.3977, 8.5483  # half way from PX4's default home to README_GOAL
    radius_m = 30.0
    events = {"events": [{"at_s": 20, "zone": {"type": "Feature", "properties": {"name": "fire", "radius_m": radius_m},
                                               "geometry": {"type": "Point", "coordinates": [lon, lat]}}}]}
    (tmp_path / "events.json").write_text(json.dumps(events))
    out = tmp_path / "run"
    run = subprocess.run(_fm2gcs("fly", "--connect", URL, "--goal", README_GOAL, "--speed", f"{SPEED:g}",
                                 "--events", str(tmp_path / "events.json"), "--out", str(out)),
                         capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    replans = json.loads((out / "replans.json").read_text())
    assert replans and replans[0]["cause"] == "zone fire", replans
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(out / "flight.tlog"))
    pts = []
    while (m := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        if m.relative_alt > 3000:
            pts.append((m.lon / 1e7, m.lat / 1e7))
    p = np.array(pts)
    d = np.linalg.norm((p - [lon, lat]) * [111_320.0 * np.cos(np.radians(lat)), 110_540.0], axis=1)
    assert d.min() > radius_m, f"a vehicle came {d.min():.0f} m from the zone's centre"
    _all_down()


def test_a_vehicle_that_vanishes_mid_flight_is_named_and_the_others_land(px4_instances, tmp_path):
    """Instance 3 killed in the formation (its link gone for good, as a radio out of range with a crashed
    autopilot): the ground station aborts, holds and lands the other two, and names vehicle 3 as not known
    to be down (exit 3)."""
    out = tmp_path / "run"
    proc = Started(_fm2gcs("fly", "--connect", URL, "--goal", README_GOAL, "--speed", f"{SPEED:g}", "--out", str(out)))
    proc.started("% of the flight", 900, "the formation")
    time.sleep(3.0)
    px4_instances[2].proc.kill()
    assert proc.finish(900) == 3, proc.tail()
    s = json.loads((out / "summary.json").read_text())
    assert s["end_states"][:2] == ["landed and disarmed"] * 2 and "landed" not in s["end_states"][2], s
    assert "vehicle 3" in (s["aborted"] or ""), s
    _all_down((1, 2))


@pytest.mark.parametrize("px4_instances", [layout(0.0)], ids=["one-home"], indirect=True)
async def test_a_serve_flight_request_flies_and_lands(px4_instances, broker, tmp_path):
    """``fm2gcs serve`` on PX4's GCS port, a real mosquitto, a fly request over the bus (Case 1 over the paper's
    terrain: with every instance at one home the terrain's ground under them all is the leader's home, where
    the plan is anchored); the retained result says everyone landed, and so do the vehicles afterwards."""
    from tests.gcs.service.test_service_flights import FLEET, SHORT_GOAL, _all_heard, _result
    from tests.gcs.service.test_serve import _ask, _client
    from tests.gcs.service.conftest import serve_process
    from tests.processes import stop_all

    svc = serve_process(broker.port, 14550, FLEET, "--speed", f"{SPEED:g}", "--runs-dir", str(tmp_path / "runs"))
    try:
        async with _client(broker.port, "pilot") as c:
            await _all_heard(c)
            await _ask(c, {"id": "f1", "action": "fly", "case": "case1", "goal": SHORT_GOAL}, b"f1", FLEET)
        res = await _result(broker.port, "f1", timeout_s=1200)
        assert res["status"] == "result" and res["summary"]["aborted"] is None, res.get("detail")
        assert res["summary"]["end_states"] == ["landed and disarmed"] * 3, res["summary"]
    finally:
        print("service", svc.tail(), sep="\n")
        stop_all(svc)
    _all_down()
