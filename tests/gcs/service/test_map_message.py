"""The map a flight flies over, as the service publishes it for the web page."""

import json

import numpy as np

from gcs.jobs.events_file import events_of
from gcs.protocol.geo import EnuFrame, GeoPoint
from gcs.service.map_message import MAX_SIDE, map_message, zone_dict, zone_on_map
from gcs.web.map_layer import checked_map
from planner.scenarios import paper_scenario

FRAME = EnuFrame(GeoPoint(47.38, 8.52, 400.0))


def test_the_ground_is_the_grids_thinned_to_the_bound_and_placed_on_the_earth():
    grid = paper_scenario().grid
    msg = map_message("f1", grid, FRAME)
    heights = np.array(msg["heights_amsl_m"])
    nx, ny, _ = grid.shape
    step = max(1, -(-max(nx, ny) // MAX_SIDE))
    assert heights.shape == (-(-ny // step), -(-nx // step)) and max(heights.shape) <= MAX_SIDE
    assert msg["cell_m"] == grid.cell_m * step
    # sample (row r, column c) is column (c * step, r * step) of the grid, AMSL: rows run south to north
    for r, c in [(0, 0), (heights.shape[0] - 1, 3), (5, heights.shape[1] - 1)]:
        top = grid.ground_top_m(np.array([c * step, r * step, 0]))
        assert abs(heights[r, c] - (float(top) + 400.0)) < 0.06
    south, west, north, east = msg["bounds_deg"]
    x0, y0, _ = grid.origin_enu_m
    x1, y1 = x0 + nx * grid.cell_m, y0 + ny * grid.cell_m
    corners = FRAME.to_geodetic([[x, y, 0.0] for x in (x0, x1) for y in (y0, y1)])
    # the box holds the grid's four corners, and each edge touches one of them (a few cm of slack)
    assert all(south - 1e-7 <= lat <= north + 1e-7 and west - 1e-7 <= lon <= east + 1e-7 for lat, lon, _ in corners)
    assert min(abs(corners[:, 0] - north)) < 1e-6 and min(abs(corners[:, 1] - west)) < 1e-6
    assert abs((north - south) * 111_179 - ny * grid.cell_m) < 2.0  # and the box is the grid's size (m a degree at 47.4 N)
    assert len(json.dumps(msg)) < 400_000


def test_a_replans_zone_is_drawn_where_the_geojson_put_it_and_the_page_takes_the_message():
    grid = paper_scenario().grid
    ring = [[8.5215, 47.3805], [8.5225, 47.3805], [8.5225, 47.3812], [8.5215, 47.3812], [8.5215, 47.3805]]
    (ev,) = events_of({"type": "Feature", "properties": {"name": "po\nnd\x1b"},
                       "geometry": {"type": "Polygon", "coordinates": [ring]}}, None, "test")
    zone = zone_on_map(ev, grid, FRAME)
    assert zone["name"] == "pond" and zone["kind"] == "exclusion"
    got = {(round(lat, 6), round(lon, 6)) for lat, lon in zone["outline"]}
    assert got == {(round(lat, 6), round(lon, 6)) for lon, lat in ring}
    # what the service publishes passes the web page's checks whole (both ends of the topic)
    seen = checked_map(json.loads(json.dumps(map_message("f1", grid, FRAME, [zone]))))
    assert seen["flight"] == "f1" and seen["zones"][0]["outline"] == zone["outline"]


def test_a_fence_circle_and_a_zone_file_polygon_are_drawn_as_what_they_are():
    """A fence circle (of a .plan uploaded to a vehicle) becomes a polygon of its radius around its centre,
    kind inclusion, named after the vehicle; a no-fly polygon of a zone file keeps its vertices and kind."""
    from pyproj import Geod

    from gcs.maps.zones import Zone, ZoneKind, load_zones

    circle = zone_dict(Zone("fence circle 0", ZoneKind.INCLUSION, centre=(47.3977, 8.5456), radius_m=120.0),
                       "vehicle 2's fence")
    assert circle["kind"] == "inclusion" and circle["name"] == "vehicle 2's fence: fence circle 0"
    lats, lons = zip(*circle["outline"])
    _, _, dist = Geod(ellps="WGS84").inv([8.5456] * len(lats), [47.3977] * len(lats), lons, lats)
    assert len(lats) >= 32 and np.all(np.abs(np.array(dist) - 120.0) < 0.05)  # the ENU frame at its centre: exact
    (hospital,) = load_zones("tests/data/zurich_nofly.geojson")
    poly = zone_dict(hospital)
    assert poly["kind"] == "exclusion" and poly["name"] == "hospital (no-fly)"
    assert {tuple(p) for p in poly["outline"]} == {(round(lat, 7), round(lon, 7)) for lat, lon in hospital.outline}
    seen = checked_map(json.loads(json.dumps(map_message("f1", paper_scenario().grid, FRAME, [circle, poly]))))
    assert [z["kind"] for z in seen["zones"]] == ["inclusion", "exclusion"]


def test_a_dems_ground_is_sent_as_the_dem_gives_it_not_in_the_grids_layers():
    grid = paper_scenario().grid
    nx, ny, _ = grid.shape
    fine = 400.0 + np.add.outer(np.arange(nx) * 0.37, np.arange(ny) * 0.11)  # (nx, ny), no two alike
    msg = map_message("f1", grid, FRAME, ground_amsl_m=fine)
    heights = np.array(msg["heights_amsl_m"])
    step = max(1, -(-max(nx, ny) // MAX_SIDE))
    assert np.allclose(heights, np.round(fine[::step, ::step].T, 1))
    assert np.array(map_message("f1", grid, FRAME, ground_amsl_m=fine[:-1])["heights_amsl_m"]).shape == heights.shape
