"""The plan over the Zurich DEM around a no-fly zone, read back by readers that are not ours: KML with
xml.etree, GeoJSON with json and shapely, the .plan files as plain JSON."""

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, shape

from gcs.maps.scenario import GeoEndpoint, MapOptions, map_scenario
from gcs.maps.zones import load_zones
from gcs.report.map_report import run_map_plan_job
from planner.fm2 import FM2Params, FlightLevel
from tests.gcs.maps.test_dem import DATA, ZURICH

NOFLY = DATA / "zurich_nofly.geojson"
START = GeoEndpoint(47.3977, 8.5456, 40.0)   # beside PX4 SITL's default home
GOAL = GeoEndpoint(47.3977, 8.5640, 40.0)    # 1.4 km east: the zone lies on the straight line
KML = "{http://www.opengis.net/kml/2.2}"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    ms = map_scenario(ZURICH, START, GOAL, MapOptions(cell_m=15.0, margin_m=500.0), [str(NOFLY)])
    res = run_map_plan_job(ms, FM2Params(flight_level=FlightLevel(3)), out)
    return ms, res, out


def test_the_path_goes_around_the_zone_and_holds_above_the_real_ground(planned):
    ms, res, out = planned
    (zone,) = load_zones(NOFLY)
    poly = shapely.Polygon([(lon, lat) for lat, lon in zone.outline])
    rows = np.loadtxt(out / "path.csv", delimiter=",", skiprows=1)
    lat, lon, alt = rows[:, 6], rows[:, 7], rows[:, 8]
    assert LineString(np.c_[lon, lat]).distance(poly) > 0  # never in it
    straight = LineString([(START.lon_deg, START.lat_deg), (GOAL.lon_deg, GOAL.lat_deg)])
    assert straight.intersects(poly)  # ... though it lies on the direct route
    ground = ms.area.ground_amsl_m[np.rint(rows[:, 0]).astype(int), np.rint(rows[:, 1]).astype(int)]
    assert (alt - ground).min() > 10.0
    assert res.zone_hits == {zone.name: 0}


def test_kml_tracks_are_3d_at_the_paths_absolute_altitudes(planned):
    ms, res, out = planned
    root = ET.parse(out / "plan.kml").getroot()
    marks = root.findall(f".//{KML}Placemark")
    lines = [m for m in marks if m.find(f"{KML}LineString") is not None]
    assert len(lines) == 1
    ls = lines[0].find(f"{KML}LineString")
    assert ls.findtext(f"{KML}altitudeMode") == "absolute"
    coords = np.array([[float(v) for v in c.split(",")] for c in ls.findtext(f"{KML}coordinates").split()])
    want = np.loadtxt(out / "path.csv", delimiter=",", skiprows=1)[:, [7, 6, 8]]
    assert coords.shape == want.shape and np.allclose(coords, want, atol=0.01)
    zones = [m for m in marks if m.find(f"{KML}Polygon") is not None]
    assert [z.findtext(f"{KML}name") for z in zones] == ["hospital (no-fly) (exclusion)"]


def test_geojson_has_tracks_zones_start_and_goal_and_reads_back_as_the_zones(planned):
    ms, res, out = planned
    doc = json.loads((out / "plan.geojson").read_text())
    roles = [f["properties"]["role"] for f in doc["features"]]
    assert sorted(roles) == ["goal", "start", "track", "zone"]
    geoms = {f["properties"]["role"]: shape(f["geometry"]) for f in doc["features"]}
    assert geoms["track"].has_z and not geoms["track"].intersects(geoms["zone"])
    assert geoms["start"].distance(shapely.Point(START.lon_deg, START.lat_deg)) < 2e-4
    assert geoms["zone"].equals_exact(shapely.Polygon([(lon, lat) for lat, lon in load_zones(NOFLY)[0].outline]), 1e-9)
    assert load_zones(out / "plan.geojson") == load_zones(NOFLY)


def test_the_plan_file_carries_the_mission_and_the_fence(planned):
    ms, res, out = planned
    doc = json.loads((out / "path.plan").read_text())
    items = doc["mission"]["items"]
    assert items[-1]["command"] == 21  # MAV_CMD_NAV_LAND at the goal
    wps = [i for i in items if i["command"] == 16]
    assert 10 <= len(wps) <= 60 and all(i["frame"] == 0 for i in wps)  # MAV_FRAME_GLOBAL: AMSL
    (poly,) = doc["geoFence"]["polygons"]
    assert poly["inclusion"] is False and len(poly["polygon"]) == 4
