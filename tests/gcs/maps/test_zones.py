"""Zones: read from GeoJSON and .plan geofences (and refused when malformed), put into the grid with
their clearance (checked against distances computed here), naming themselves when they stop a plan."""

import json
import math

import numpy as np
import pytest

from gcs.files.errors import FileFormatError
from gcs.files.qgc_plan import Plan, parse_plan, plan_to_json
from gcs.maps.area import AreaSpec, area_from_dem, bounds_lonlat
from gcs.maps.dem import read_dem
from gcs.maps.zone_grid import ZoneError, check_endpoints, explain_blocked, fence_items, zone_mask, zoned_grid
from gcs.maps.zones import AltitudeRef, ZoneKind, load_zones, zones_from_fence, zones_from_geojson_text
from tests.gcs.maps.test_dem import SITL_HOME, ZURICH

SPEC = AreaSpec(cell_m=10.0, headroom_m=150.0, centre=SITL_HOME, size_m=(1200.0, 800.0))


@pytest.fixture(scope="module")
def area():
    return area_from_dem(read_dem(ZURICH, bounds_lonlat(SPEC)), SPEC)


def _fc(*features):
    return json.dumps({"type": "FeatureCollection", "features": list(features)})


def _poly(coords_lonlat, **props):
    return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [coords_lonlat]}}


def _cyl(lat, lon, r, **props):
    return {"type": "Feature", "properties": {"radius_m": r, **props}, "geometry": {"type": "Point", "coordinates": [lon, lat]}}


SQUARE = [[8.5440, 47.3970], [8.5470, 47.3970], [8.5470, 47.3985], [8.5440, 47.3985], [8.5440, 47.3970]]


def test_geojson_zones_read_with_their_properties():
    zones = zones_from_geojson_text(_fc(_poly(SQUARE, name="school", floor_m=20, ceiling_m=80, altitude_ref="agl"),
                                        _cyl(47.398, 8.550, 120.0, name="tower", kind="exclusion"),
                                        _poly(SQUARE, kind="inclusion")), "z.geojson")
    assert [z.name for z in zones] == ["school", "tower", "zone 2"]
    school, tower, fence = zones
    assert (school.floor_m, school.ceiling_m, school.ref) == (20.0, 80.0, AltitudeRef.AGL)
    assert len(school.outline) == 4 and school.outline[0] == (47.3970, 8.5440)
    assert tower.is_cylinder and tower.radius_m == 120.0 and tower.full_height
    assert fence.kind is ZoneKind.INCLUSION


@pytest.mark.parametrize("text, message", [
    ("hello", "not GeoJSON (not JSON"),
    ('{"type": "Topology"}', "not GeoJSON (no FeatureCollection"),
    ("[" * 50000 + "]" * 50000, "not GeoJSON"),
    (_fc(_poly([[8.544, 47.397], [8.547, 47.3985], [8.547, 47.397], [8.544, 47.3985], [8.544, 47.397]], name="bow")),
     "feature 0 ('bow'): the polygon is not simple (Self-intersection"),
    (_fc(_poly([[8.544, 47.397], [8.547, 147.0], [8.547, 47.4], [8.544, 47.397]])), "latitude 147.0 is not a number in -90..90"),
    (_fc(_poly([[8.544, 47.397], [8.547, 47.397], [8.544, 47.397]])), "needs 3 distinct vertices"),
    (_fc({"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [8.5, 47.4]}}),
     "a Point zone needs properties.radius_m"),
    (_fc(_cyl(47.4, 8.5, -5)), "radius_m -5 is not a positive number"),
    (_fc(_poly(SQUARE, floor_m=50, ceiling_m=10)), "floor 50 m is not below ceiling 10 m"),
    (_fc(_poly(SQUARE, kind="maybe")), "kind must be exclusion or inclusion"),
    (_fc({"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": [[8.5, 47.4]]}}),
     "geometry 'LineString' is not a Polygon"),
    (_fc(), "holds no zones"),
])
def test_bad_zone_files_are_one_error_naming_the_file_and_the_feature(text, message):
    with pytest.raises(FileFormatError) as e:
        zones_from_geojson_text(text, "z.geojson")
    assert str(e.value).startswith("z.geojson: ") and message in str(e.value) and "\n" not in str(e.value)


def test_a_plan_geofence_reads_as_zones_and_the_zones_upload_as_that_fence(tmp_path):
    zones = zones_from_geojson_text(_fc(_poly(SQUARE, name="a"), _cyl(47.398, 8.550, 120.0, name="b"),
                                        _poly(SQUARE, name="c", ceiling_m=600)), "z.geojson")
    items, left = fence_items(zones)
    assert [z.name for z in left] == ["c"]  # PX4's fence zones are full height: a ceiling stays in the plan only
    f = tmp_path / "fence.plan"
    f.write_text(json.dumps(plan_to_json(Plan([], items, [], None))))
    doc = json.loads(f.read_text())  # QGroundControl's layout, read as plain JSON
    assert len(doc["geoFence"]["polygons"]) == 1 and len(doc["geoFence"]["polygons"][0]["polygon"]) == 4
    assert doc["geoFence"]["circles"][0]["circle"]["radius"] == 120.0
    back = load_zones(f)
    assert [(z.kind, z.is_cylinder) for z in back] == [(ZoneKind.EXCLUSION, False), (ZoneKind.EXCLUSION, True)]
    assert np.allclose(back[0].outline, zones[0].outline, atol=1e-7)
    assert zones_from_fence(parse_plan(f.read_text()).fence, "x") == back


def _column_centres(area):
    g = area.grid
    e = g.origin_enu_m[0] + (np.arange(g.shape[0]) + 0.5) * g.cell_m
    n = g.origin_enu_m[1] + (np.arange(g.shape[1]) + 0.5) * g.cell_m
    return np.meshgrid(e, n, indexing="ij")


def test_a_cylinder_takes_every_column_it_touches_and_none_beyond_its_clearance(area):
    lat, lon, r, clear = 47.3980, 8.5470, 100.0, 20.0
    (zone,) = zones_from_geojson_text(_fc(_cyl(lat, lon, r)), "z")
    m = zone_mask(area, zone, clear)
    E, N = _column_centres(area)
    ce, cn, _ = area.frame.from_geodetic([lat, lon, 0.0])
    d = np.hypot(E - ce, N - cn)
    cols = m.any(axis=2)
    half_diag = area.grid.cell_m * math.sqrt(2) / 2
    assert cols[d <= r + clear].all()
    assert not cols[d > r + clear + half_diag + 0.5].any()
    assert m[cols].all()  # full height: the whole column


def test_floor_and_ceiling_above_the_ground_leave_the_rest_free(area):
    (zone,) = zones_from_geojson_text(_fc(_poly(SQUARE, floor_m=30, ceiling_m=60, altitude_ref="agl")), "z")
    m = zone_mask(area, zone, 0.0)
    i, j = area.column_of(47.3977, 8.5455)
    z = area.grid.origin_enu_m[2] + (np.arange(area.grid.shape[2]) + 0.5) * area.grid.cell_m
    agl = z + area.lift_m[i, j] - area.ground_amsl_m[i, j]
    assert m[i, j][(agl >= 30) & (agl <= 60)].all()
    assert not m[i, j][(agl < 30) | (agl > 60)].any()


def test_an_inclusion_fence_makes_its_outside_an_obstacle(area):
    (zone,) = zones_from_geojson_text(_fc(_poly(SQUARE, kind="inclusion")), "z")
    m = zone_mask(area, zone, 0.0)
    assert m[0, 0].all() and m[-1, -1].all()
    i, j = area.column_of(47.39775, 8.5455)
    assert not m[i, j].any()


def test_a_start_in_a_zone_and_a_zone_across_the_way_are_named(area):
    wall = [[8.5450, 47.3930], [8.5460, 47.3930], [8.5460, 47.4030], [8.5450, 47.4030], [8.5450, 47.3930]]
    zones = zones_from_geojson_text(_fc(_poly(wall, name="wall"), _cyl(47.3990, 8.5500, 40.0, name="mast")), "z")
    zg = zoned_grid(area, zones, 10.0)
    start = area.ijk_of(47.3977, 8.5420, 50)
    goal = area.ijk_of(47.3977, 8.5490, 50)
    with pytest.raises(ZoneError, match="the start .* is inside exclusion zone 'mast'"):
        check_endpoints(zg, {"goal": goal, "start": area.ijk_of(47.3990, 8.5500, 50)})
    assert explain_blocked(zg, area.grid, start, goal) == "closed by exclusion zone 'wall'"
    open_way = zoned_grid(area, zones[1:], 10.0)
    assert explain_blocked(open_way, area.grid, start, goal) is None
