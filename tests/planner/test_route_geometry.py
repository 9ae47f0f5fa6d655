"""Route geometry: the least distance between two segments, against a fine sampling of both."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.route_geometry import segment_distance_2d

coord = st.floats(-50.0, 50.0)
point = st.tuples(coord, coord)


@settings(max_examples=200, deadline=None)
@given(point, point, point, point)
def test_segment_distance_is_the_least_distance_between_their_points(a1, a2, b1, b2):
    a1, a2, b1, b2 = (np.array(p) for p in (a1, a2, b1, b2))
    t = np.linspace(0.0, 1.0, 801)[:, None]
    pa, pb = a1 + t * (a2 - a1), b1 + t * (b2 - b1)
    sampled = np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2))
    d = segment_distance_2d(a1, a2, b1, b2)
    step = max(np.linalg.norm(a2 - a1), np.linalg.norm(b2 - b1)) / 800
    assert d <= sampled + 1e-9 and sampled <= d + step + 1e-9


def test_crossing_segments_touch_and_a_point_is_a_segment():
    assert segment_distance_2d([0, 0], [10, 10], [0, 10], [10, 0]) == 0.0
    assert np.isclose(segment_distance_2d([0, 0], [10, 0], [5, 3], [5, 3]), 3.0)
    assert np.isclose(segment_distance_2d([0, 0], [0, 0], [3, 4], [3, 4]), 5.0)
    assert np.isclose(segment_distance_2d([0, 0], [10, 0], [12, 0], [20, 0]), 2.0)  # on one line, apart
