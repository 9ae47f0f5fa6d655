"""Where the simulator puts its vehicles' homes: a line east of the first, or a field of rows."""

import numpy as np
from pyproj import Geod

from sim.server import DEFAULT_HOME, line_of_homes


def _east_north_m(a, b) -> tuple[float, float]:
    """Metres east and north of ``a`` to ``b`` by pyproj's geodesic (independent of the simulator's frames)."""
    az, _, dist = Geod(ellps="WGS84").inv(a.lon_deg, a.lat_deg, b.lon_deg, b.lat_deg)
    return dist * np.sin(np.radians(az)), dist * np.cos(np.radians(az))


def test_a_field_of_homes_is_rows_of_per_row_each_spacing_south_of_the_one_before():
    """Seven homes in rows of three, 5 m apart: east along a row, the next row 5 m south, all at the first
    home's altitude (within two millimetres); without rows, one line east."""
    field = line_of_homes(7, DEFAULT_HOME, 5.0, per_row=3)
    got = np.array([_east_north_m(field[0], h) if k else (0.0, 0.0) for k, h in enumerate(field)])
    want = np.array([[0, 0], [5, 0], [10, 0], [0, -5], [5, -5], [10, -5], [0, -10]], float)
    assert np.abs(got - want).max() < 2e-3  # (the geodesic is at sea level: 488 m up, 0.08 mm a metre more)
    assert max(abs(h.alt_amsl_m - DEFAULT_HOME.alt_amsl_m) for h in field) < 1e-2  # the ENU plane, 10 m out
    line = line_of_homes(4, DEFAULT_HOME, 5.0)
    got = np.array([_east_north_m(line[0], h) for h in line[1:]])
    assert np.abs(got - np.column_stack([np.arange(1, 4) * 5.0, np.zeros(3)])).max() < 2e-3
