"""The plan placed where the vehicles stand: the start column over the anchor's home, the terrain's
ground there at the home's altitude (round trip through the geodesy)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.flight.placement import anchored_origin, ground_amsl_m
from gcs.protocol.geo import EnuFrame, GeoPoint
from planner.scenarios import PAPER_START_IJK, paper_scenario

GRID = paper_scenario().grid


@settings(max_examples=30, deadline=None)
@given(st.floats(-70, 70), st.floats(-179, 179), st.floats(-100, 4000),
       st.tuples(st.integers(0, 119), st.integers(0, 89)))
def test_the_start_lands_on_the_home_with_the_ground_at_its_altitude(lat, lon, alt, column):
    home = GeoPoint(lat, lon, alt)
    start = (column[0], column[1], 30)
    origin = anchored_origin(GRID, start, home)
    frame = EnuFrame(origin)
    s = GRID.index_to_enu(np.array(start, float))
    ground_enu = GRID.ground_top_m(np.array([start]))[0]
    got = frame.to_geodetic([s[0], s[1], ground_enu])
    miss = EnuFrame(home).from_geodetic(got)
    assert np.linalg.norm(miss) < 0.01
    ground, inside = ground_amsl_m(GRID, frame, [home.lat_deg, home.lon_deg, home.alt_amsl_m])
    assert inside and abs(float(ground) - alt) < 0.05


def test_px4_sitl_default_home_anchors_the_paper_plan_at_its_ground():
    home = GeoPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's default home
    origin = anchored_origin(GRID, PAPER_START_IJK, home)
    ground, inside = ground_amsl_m(GRID, EnuFrame(origin), [home.lat_deg, home.lon_deg, home.alt_amsl_m])
    assert inside and abs(float(ground) - 488.0) < 0.05
    far = EnuFrame(home).to_geodetic([2000.0, 0.0, 0.0])  # 2 km east: the map ends 1350 m east of the start
    _, inside_far = ground_amsl_m(GRID, EnuFrame(origin), far)
    assert not inside_far
