"""``fm2gcs fly --events FILE``: timed events for a flight, for tests and rehearsals.

The file is JSON::

    {"events": [
      {"at_s": 20, "zone": {"type": "Feature", "properties": {"name": "fire", "radius_m": 60},
                            "geometry": {"type": "Point", "coordinates": [8.5262, 47.3861]}}},
      {"at_s": 45, "goal": [60, 40, 26]}
    ]}

``at_s``: the vehicles' seconds since the formation phase began; ``zone``: one GeoJSON feature, as a
``--zones`` file holds them (Polygon, MultiPolygon, or Point with ``radius_m``); ``goal``: a grid cell.
Every field is checked; a bad one is one line naming the file and the event.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from gcs.files.errors import FileFormatError
from gcs.files.input_file import read_text_file
from gcs.flight.events import EventKind, FlightEvent
from gcs.maps.area import area_of_grid
from gcs.maps.zone_grid import outline_enu, zone_mask
from gcs.maps.zones import Zone, zones_from_geojson_text
from planner.grid import Grid

MAX_EVENTS = 100
MAX_BYTES = 4 * 1024 * 1024


def zone_event(zone: Zone, at_s: float | None, clearance_m: float) -> FlightEvent:
    """The event of one zone appearing at ``at_s`` (None: now), kept ``clearance_m`` away."""
    def cells(grid: Grid, frame) -> np.ndarray:
        return zone_mask(area_of_grid(grid, frame), zone, clearance_m)

    def outline(grid: Grid, frame) -> np.ndarray:
        return np.asarray(outline_enu(area_of_grid(grid, frame), zone).exterior.coords)

    return FlightEvent(EventKind.ZONE, zone.name, at_s, zone_cells=cells, zone_outline=outline)


def parse_events(text: str, source: str, clearance_m: float = 15.0) -> list[FlightEvent]:
    """The events of an events file's text, in time order; FileFormatError naming ``source`` and the event."""
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as e:
        raise FileFormatError(f"{source}: not JSON ({getattr(e, 'msg', 'nested too deeply')})") from None
    events = doc.get("events") if isinstance(doc, dict) else None
    if not isinstance(events, list) or not events:
        raise FileFormatError(f'{source}: no "events" list at the top')
    if len(events) > MAX_EVENTS:
        raise FileFormatError(f"{source}: {len(events)} events, more than {MAX_EVENTS}")
    out = []
    for k, ev in enumerate(events):
        where = f"{source}: event {k}"
        if not isinstance(ev, dict) or set(ev) - {"at_s", "zone", "goal"}:
            raise FileFormatError(f"{where}: an object of at_s and one of zone or goal")
        at = ev.get("at_s")
        if isinstance(at, bool) or not isinstance(at, (int, float)) or not math.isfinite(at) or not 0 <= at <= 1e6:
            raise FileFormatError(f"{where}: at_s must be seconds from the formation's start (0 to 1e6), got {at!r}")
        out += events_of(ev.get("zone"), ev.get("goal"), where, clearance_m, float(at))
    return sorted(out, key=lambda e: e.at_s)


def events_of(zone: dict | None, goal, where: str, clearance_m: float = 15.0, at_s: float | None = None) -> list[FlightEvent]:
    """The events of one zone (a GeoJSON feature) or one new goal (a grid cell), at ``at_s`` (None: now);
    FileFormatError naming ``where`` for anything else."""
    if (zone is None) == (goal is None):
        raise FileFormatError(f"{where}: needs one of zone or goal")
    if goal is not None:
        if not (isinstance(goal, (list, tuple)) and len(goal) == 3 and all(
                isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 100_000 for v in goal)):
            raise FileFormatError(f"{where}: goal must be a grid cell [i, j, k], got {goal!r}")
        return [FlightEvent(EventKind.GOAL, "goal", at_s, goal_ijk=tuple(goal))]
    return [zone_event(z, at_s, clearance_m) for z in zones_from_geojson_text(json.dumps(zone), where)]


def load_events(path: Path | str, clearance_m: float = 15.0) -> list[FlightEvent]:
    """The events of the file at ``path`` (see the module)."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_BYTES:
            raise FileFormatError(f"{p}: larger than {MAX_BYTES // (1024 * 1024)} MB")
    except OSError as e:
        raise FileFormatError(f"cannot read the events file {p}: {e.strerror}") from None
    text = read_text_file(p, "events file")
    return parse_events(text, str(p), clearance_m)


def check_events(events: list[FlightEvent], grid: Grid, source: str) -> None:
    """Every new goal inside the plan's grid and free; FileFormatError naming the one that is not."""
    for ev in events:
        if ev.kind is EventKind.GOAL:
            when = f" at {ev.at_s:g} s" if ev.at_s is not None else ""
            if not grid.contains(ev.goal_ijk):
                raise FileFormatError(f"{source}: the goal {list(ev.goal_ijk)}{when} is outside the grid "
                                      f"{list(grid.shape)}")
            if not grid.is_free(ev.goal_ijk):
                raise FileFormatError(f"{source}: the goal {list(ev.goal_ijk)}{when} is inside terrain")
