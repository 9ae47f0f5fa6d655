import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gcs.protocol.geo import EnuFrame, GeoPoint, NedFrame, enu_to_ned, ned_to_enu

ZURICH = GeoPoint(47.397742, 8.545594, 488.0)
offsets = st.tuples(st.floats(-10_000, 10_000), st.floats(-10_000, 10_000), st.floats(-500, 2000))
origins = st.builds(GeoPoint, st.floats(-80, 80), st.floats(-179, 179), st.floats(-100, 4000))


@settings(max_examples=200)
@given(origins, st.lists(offsets, min_size=1, max_size=30))
def test_enu_geodetic_round_trip_below_a_millimetre(origin, pts):
    f = EnuFrame(origin)
    p = np.array(pts)
    back = f.from_geodetic(f.to_geodetic(p))
    assert np.abs(back - p).max() < 1e-3


@settings(max_examples=300)
@given(st.floats(-90, 90), st.floats(-180, 180), st.floats(-500, 9000))
def test_one_point_to_ecef_in_plain_floats_is_pyprojs_to_the_bit(lat, lon, alt):
    from gcs.protocol.geo import _TO_ECEF, geodetic_to_ecef

    assert geodetic_to_ecef(lat, lon, alt) == tuple(float(v) for v in _TO_ECEF.transform(lon, lat, alt))


@settings(max_examples=100)
@given(origins, st.lists(offsets, min_size=1, max_size=10))
def test_one_point_from_geodetic_is_the_arrays_within_a_nanometre(origin, pts):
    f = EnuFrame(origin)
    lla = f.to_geodetic(np.array(pts))
    one_by_one = np.array([f.from_geodetic(p) for p in lla])
    assert np.abs(one_by_one - f.from_geodetic(lla)).max() < 1e-9
    east_north = np.array([f.east_north_of(lat, lon) for lat, lon, _ in lla])
    assert np.abs(east_north - f.from_geodetic(np.column_stack([lla[:, :2], np.zeros(len(lla))]))[:, :2]).max() < 1e-9


@settings(max_examples=200)
@given(origins, st.lists(offsets, min_size=1, max_size=30))
def test_ned_geodetic_round_trip_below_a_millimetre(origin, pts):
    f = NedFrame(origin)
    p = np.array(pts)
    assert np.abs(f.from_geodetic(f.to_geodetic(p)) - p).max() < 1e-3


def test_enu_axes_and_altitude_reference():
    f = EnuFrame(ZURICH)
    lla = f.to_geodetic(np.array([[0, 1000.0, 0], [1000.0, 0, 0], [0, 0, 50.0]]))
    assert lla[0, 0] > ZURICH.lat_deg and lla[0, 1] == pytest.approx(ZURICH.lon_deg, abs=1e-9)
    assert lla[1, 1] > ZURICH.lon_deg
    assert lla[2, 2] == pytest.approx(ZURICH.alt_amsl_m + 50.0, abs=1e-6)
    # 1 km north is about 1/111.2 of a degree of latitude here.
    assert (lla[0, 0] - ZURICH.lat_deg) * 111_200 == pytest.approx(1000, rel=2e-3)


def test_grid_to_vehicle_frame_with_a_different_home():
    grid = EnuFrame(ZURICH)
    home = GeoPoint(47.3978, 8.5460, 490.0)
    veh = NedFrame(home)
    pts = np.array([[100.0, 200.0, 30.0], [-3000.0, 4000.0, 10.0]])
    ned = enu_to_ned(grid, veh, pts)
    # the vehicle's home seen from the grid; PX4's spherical projection scales horizontal metres by
    # up to ~0.3 % against the ellipsoid's (R = 6371 km against the local radii of curvature).
    home_enu = grid.from_geodetic([home.lat_deg, home.lon_deg, home.alt_amsl_m])
    assert ned[0, 0] == pytest.approx(pts[0, 1] - home_enu[1], rel=4e-3)
    assert ned[0, 1] == pytest.approx(pts[0, 0] - home_enu[0], rel=4e-3)
    assert ned[0, 2] == pytest.approx(-(pts[0, 2] - home_enu[2]), abs=0.05)
    assert np.abs(ned_to_enu(grid, veh, ned) - pts).max() < 1e-3
