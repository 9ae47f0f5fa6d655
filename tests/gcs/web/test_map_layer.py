"""The page's ground: a map message checked as hostile, and its hillshade."""

import io
import json
import math

import numpy as np
import pytest
from PIL import Image

from gcs.web.fleet_view import FleetView
from gcs.web.map_layer import GENTLE_SLOPE, SUN_ALTITUDE_DEG, SUN_AZIMUTH_DEG, checked_map, hillshade, map_png


def _map(**over) -> dict:
    doc = {"flight": "f1", "bounds_deg": [47.38, 8.52, 47.39, 8.53], "cell_m": 15.0,
           "heights_amsl_m": [[400.0 + i + j for i in range(4)] for j in range(3)],
           "zones": [{"name": "pond", "kind": "exclusion", "outline": [[47.381, 8.521], [47.381, 8.522], [47.382, 8.522]]}]}
    doc.update(over)
    return doc


BAD = [
    ("bounds inverted", {"bounds_deg": [47.39, 8.52, 47.38, 8.53]}),
    ("bounds over a degree", {"bounds_deg": [47.0, 8.0, 48.5, 8.5]}),
    ("bounds off the earth", {"bounds_deg": [91.0, 8.52, 92.0, 8.53]}),
    ("a NaN bound", {"bounds_deg": [math.nan, 8.52, 47.39, 8.53]}),
    ("a boolean bound", {"bounds_deg": [True, 8.52, 47.39, 8.53]}),
    ("heights ragged", {"heights_amsl_m": [[1.0, 2.0], [1.0]]}),
    ("heights with NaN", {"heights_amsl_m": [[1.0, math.nan], [1.0, 2.0]]}),
    ("heights as text", {"heights_amsl_m": [["1", "2"], ["1", "2"]]}),
    ("heights too many rows", {"heights_amsl_m": [[1.0, 2.0]] * 300}),
    ("heights one row", {"heights_amsl_m": [[1.0, 2.0]]}),
    ("height of the moon", {"heights_amsl_m": [[1.0, 2.0], [1.0, 4e8]]}),
    ("cell of 0 m", {"cell_m": 0}),
    ("zones not a list", {"zones": {"a": 1}}),
    ("a zone of two vertices", {"zones": [{"name": "z", "kind": "exclusion", "outline": [[47.38, 8.52], [47.381, 8.52]]}]}),
    ("a zone of another kind", {"zones": [{"name": "z", "kind": "teleport", "outline": [[47.38, 8.52]] * 3}]}),
    ("a zone name with a newline", {"zones": [{"name": "a\nb", "kind": "exclusion", "outline": [[47.38, 8.52]] * 3}]}),
    ("a vertex off the earth", {"zones": [{"name": "z", "kind": "exclusion", "outline": [[47.38, 8.52], [47.38, 200.0],
                                                                                           [47.39, 8.52]]}]}),
    ("too many zones", {"zones": [{"name": "z", "kind": "exclusion", "outline": [[47.38, 8.52]] * 3}] * 101}),
    ("a flight id with a NUL", {"flight": "f\x001"}),
]


@pytest.mark.parametrize("what, over", BAD, ids=[b[0] for b in BAD])
def test_a_bad_field_refuses_the_whole_map_and_the_view_counts_it(what, over):
    with pytest.raises(ValueError):
        checked_map(_map(**over))
    view = FleetView(["alpha"])
    view.on_message("fm2gcs/alpha/map", json.dumps(_map()).encode(), 0.0)
    view.on_message("fm2gcs/alpha/map", json.dumps(_map(**over)).encode(), 1.0)
    snap = view.snapshot()
    assert snap["counters"]["dropped"] == 1 and snap["fleets"]["alpha"]["map"]["version"] == 1  # the good one stays


def test_the_view_shows_a_map_with_its_version_and_forgets_a_cleared_one():
    view = FleetView(["alpha"])
    view.on_message("fm2gcs/alpha/map", json.dumps(_map()).encode(), 0.0)
    m = view.snapshot()["fleets"]["alpha"]["map"]
    assert m["version"] == 1 and m["bounds_deg"] == [47.38, 8.52, 47.39, 8.53] and m["zones"][0]["name"] == "pond"
    assert "heights" not in m  # the page fetches the hillshade as an image
    view.on_message("fm2gcs/alpha/map", b"", 1.0)
    assert view.snapshot()["fleets"]["alpha"]["map"] is None


def test_the_hillshade_lights_slopes_facing_the_north_west_sun():
    flat = hillshade(np.zeros((5, 5)), 10.0)
    ramp = np.add.outer(np.arange(5.0), np.arange(5.0)) * 10.0  # rows north, columns east: rises to the NE
    faces_sw = hillshade(ramp, 10.0)                     # its slope faces south-west: side-lit
    faces_nw = hillshade(np.add.outer(-np.arange(5.0), np.arange(5.0)) * 10.0, 10.0)  # rises to the SE
    faces_se = hillshade(np.add.outer(np.arange(5.0), -np.arange(5.0)) * 10.0, 10.0)  # rises to the NW
    assert flat[2, 2] == round(60 + 195 * math.sin(math.radians(45)))
    assert faces_nw[2, 2] > flat[2, 2] > faces_sw[2, 2] > faces_se[2, 2]


def test_the_png_is_north_up_and_decodes_as_the_grey_it_was_given():
    heights = np.zeros((6, 4))
    heights[4:, :] = np.add.outer(-np.arange(2.0), np.arange(4.0)) * 20.0  # a lit bump in the north rows only
    png = map_png({"heights": heights, "cell_m": 10.0})
    img = Image.open(io.BytesIO(png))
    assert img.size == (4, 6) and img.mode == "L"
    pixels = np.asarray(img)
    assert (pixels == hillshade(heights, 10.0)[::-1]).all()  # first image row = the northmost samples
    assert pixels[0, 1] != pixels[-1, 1]


def test_gentle_ground_is_drawn_steeper_so_that_its_shape_shows_and_steep_ground_as_it_is():
    ramp = np.add.outer(np.arange(9.0), -np.arange(9.0))  # rises to the NW (faces away from the sun), slope 0.14
    gentle = hillshade(ramp, 10.0)
    raised = hillshade(ramp * GENTLE_SLOPE / float(np.hypot(0.1, 0.1)), 10.0)  # its slope at GENTLE_SLOPE, as is
    assert gentle[4, 4] == raised[4, 4] and int(gentle[4, 4]) < int(hillshade(np.zeros((9, 9)), 10.0)[4, 4]) - 40
    steep = np.add.outer(np.arange(9.0), np.arange(9.0)) * 10.0  # 1 m a metre both ways: not raised
    az, alt = math.radians(SUN_AZIMUTH_DEG), math.radians(SUN_ALTITUDE_DEG)
    lit = (-math.sin(az) * math.cos(alt) - math.cos(az) * math.cos(alt) + math.sin(alt)) / math.sqrt(3.0)
    assert hillshade(steep, 10.0)[4, 4] == round(60 + 195 * lit)
