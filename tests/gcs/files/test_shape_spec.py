"""``--shape`` specs: every kind, metres to cells, one-line errors."""

import numpy as np
import pytest

from gcs.files.shape_spec import parse_shape
from planner.errors import PlanningError


def test_every_kind_of_shape():
    assert np.allclose(parse_shape("triangle", 15.0).offsets_cells, [[-8, 8, 0], [-8, -8, 0]])  # the paper's
    assert np.allclose(parse_shape("triangle:30,60", 15.0).offsets_cells, [[-4, 4, 0], [-4, -4, 0]])
    p = parse_shape("polygon:5,150", 15.0)
    assert p.n_followers == 4 and np.isclose(np.linalg.norm(p.offsets_cells[1, :2] - [-10, 0]), 10)
    b = parse_shape("block:6,45", 15.0)
    assert b.n_followers == 6 and np.isclose(np.diff(np.unique(b.offsets_cells[:, 1]))[0], 3)
    s = parse_shape("swarm:4,30", 15.0)
    assert not s.has_leader and s.n_vehicles == 4


def test_offsets_from_a_csv_file(tmp_path):
    f = tmp_path / "v.csv"
    f.write_text("# forward, left, up (m)\n-30,30,0\n-30,-30,15\n")
    sh = parse_shape(f"offsets:{f}", 15.0)
    assert np.allclose(sh.offsets_cells, [[-2, 2, 0], [-2, -2, 1]])


@pytest.mark.parametrize("spec, why", [
    ("hexagon", "unknown shape"), ("triangle:1", "expected 2 numbers"), ("polygon:2,100", "at least 3 sides"),
    ("block:x,1", "expected numbers"), ("swarm:0,10", "at least one"), ("offsets:/no/such.csv", "cannot read"),
    ("polygon:4.5,100", "whole number of at least 3 sides"), ("polygon:nan,3", "expected finite numbers"),
    ("swarm:inf,5", "expected finite numbers"), ("block:1e9,10", "at most 254 followers"),
    ("block:254,10", "a formation of 255 vehicles: at most 254"), ("swarm:255,100", "at most 254 vehicles"),
])
def test_bad_specs_say_why(spec, why):
    with pytest.raises(PlanningError, match=why):
        parse_shape(spec, 15.0)
