"""Events files for ``fm2gcs fly --events``: what they hold becomes flight events; every bad field is one
line naming the file and the event (and, from the command line, exit 2 with nothing armed or written)."""

import json

import numpy as np
import pytest

from gcs.files.errors import FileFormatError
from gcs.flight.events import EventKind
from gcs.flight.placement import DEFAULT_ORIGIN
from gcs.jobs.events_file import check_events, parse_events
from gcs.protocol.geo import EnuFrame
from planner.scenarios import paper_scenario
from tests.gcs.cli.test_bad_input import assert_refused

ZONE = {"type": "Feature", "properties": {"name": "fire", "radius_m": 60},
        "geometry": {"type": "Point", "coordinates": [8.5262, 47.3861]}}


def test_a_zone_and_a_goal_become_timed_events_and_the_zone_its_cells():
    events = parse_events(json.dumps({"events": [{"at_s": 45, "goal": [60, 40, 26]}, {"at_s": 20, "zone": ZONE}]}), "f")
    assert [(e.kind, e.at_s) for e in events] == [(EventKind.ZONE, 20.0), (EventKind.GOAL, 45.0)]
    grid, frame = paper_scenario().grid, EnuFrame(DEFAULT_ORIGIN)
    cells = events[0].zone_cells(grid, frame)
    centre = frame.from_geodetic([47.3861, 8.5262, 0.0])
    ij = np.argwhere(cells.any(axis=2))
    d = np.linalg.norm(grid.index_to_enu(np.c_[ij, np.zeros(len(ij))])[:, :2] - centre[:2], axis=1)
    # every column within the radius is taken, none beyond radius + clearance + half a cell's diagonal
    assert d.max() <= 60 + 15 + 15 * 2 ** 0.5 / 2 and cells.any(axis=2).sum() >= np.pi * 60 ** 2 / 15 ** 2
    assert np.allclose(np.linalg.norm(events[0].zone_outline(grid, frame)[:, :2] - centre[:2], axis=1), 60, atol=0.5)
    check_events(events, grid, "f")


@pytest.mark.parametrize("doc, why", [
    ("{", "f: not JSON"),
    ({"events": []}, 'no "events" list'),
    ({"events": [{"at_s": -1, "goal": [1, 2, 3]}]}, "event 0: at_s must be seconds"),
    ({"events": [{"at_s": float("nan"), "goal": [1, 2, 3]}]}, "event 0: at_s"),
    ({"events": [{"at_s": 1, "goal": [1, 2]}]}, "event 0: goal must be a grid cell"),
    ({"events": [{"at_s": 1, "goal": [1, 2, 3], "zone": ZONE}]}, "event 0: needs one of zone or goal"),
    ({"events": [{"at_s": 1, "wind": 3}]}, "event 0: an object of at_s"),
    ({"events": [{"at_s": 1, "goal": [1, 2, 3]}, {"at_s": 2, "zone": {"type": "Feature", "properties": {},
                  "geometry": {"type": "Point", "coordinates": [8.5, 47.4]}}}]}, "event 1: feature 0"),
    ({"events": [{"at_s": 1, "goal": [1, 2, 3]}] * 101}, "101 events, more than 100"),
])
def test_a_bad_events_file_is_refused_naming_the_event(doc, why):
    with pytest.raises(FileFormatError, match=None) as e:
        parse_events(doc if isinstance(doc, str) else json.dumps(doc), "f")
    assert why in str(e.value), str(e.value)


def test_a_goal_off_the_grid_or_in_the_terrain_is_refused():
    grid = paper_scenario().grid
    for goal, why in (([500, 40, 26], "is outside the grid"), ([60, 40, 0], "is inside terrain")):
        events = parse_events(json.dumps({"events": [{"at_s": 3, "goal": goal}]}), "f")
        with pytest.raises(FileFormatError, match=why):
            check_events(events, grid, "f")


@pytest.mark.parametrize("doc, why", [
    ({"events": [{"at_s": 1, "goal": [60, 40, 0]}]}, "events.json: the goal [60, 40, 0] at 1 s is inside terrain"),
    ({"events": [{"at_s": "soon", "goal": [60, 40, 26]}]}, "events.json: event 0: at_s"),
])
def test_fly_refuses_a_bad_events_file_in_one_line_before_anything(tmp_path, doc, why):
    (tmp_path / "events.json").write_text(json.dumps(doc))
    assert_refused(tmp_path, ["fly", "--connect", "udpin://127.0.0.1:0", "--events", "{t}/events.json",
                              "--out", "{t}/out"], why)
