"""The map a flight flies over, as the service publishes it for the web page (retained on ``fm2gcs/<fleet>/map``):
the plan's ground heights, thinned to at most MAX_SIDE columns a side, where that ground lies on the Earth, and
the zones the flight keeps to (of the service's zone files, of the fences uploaded to its vehicles, and those its
replans were given). Pure: a grid, a frame and zones in, a
JSON-ready dict out.

The message (every number in metres or degrees):
    ``flight``: the flight's request id; ``bounds_deg``: ``[south, west, north, east]`` of the ground's box;
    ``cell_m``: the edge of one height sample; ``heights_amsl_m``: rows from south to north, each from west to
    east (``ny`` rows of ``nx``); ``zones``: ``{"name", "kind", "outline": [[lat, lon], ...]}`` (a cylinder as
    the polygon the planner keeps out of).
"""

from __future__ import annotations

import math

import numpy as np

from gcs.protocol.geo import EnuFrame, GeoPoint

#: Height samples a side, at most (160 x 160 x ~7 bytes of JSON: under 200 kB).
MAX_SIDE = 160
#: Zones kept in the message, at most (the newest).
MAX_ZONES = 50
#: Vertices of one zone's outline, at most (a longer one is thinned).
MAX_VERTICES = 500


def ground_heights(grid, frame: EnuFrame, max_side: int = MAX_SIDE,
                   ground_amsl_m: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """The grid's ground (AMSL m) as an array shape ``(ny, nx)`` (rows south to north, columns west to east),
    every ``step``-th column kept so that neither side exceeds ``max_side``; and one sample's edge in metres.
    ``ground_amsl_m (nx, ny)``: the ground at each column's centre, where it is known finer than the grid's
    layers (a DEM's: :class:`gcs.maps.area.MapArea`); else the top of each column's terrain cells."""
    nx, ny, _ = grid.shape
    step = max(1, math.ceil(max(nx, ny) / max_side))
    if ground_amsl_m is not None and np.shape(ground_amsl_m) == (nx, ny):
        return np.asarray(ground_amsl_m, dtype=float)[::step, ::step].T, grid.cell_m * step
    top_enu_z = grid.origin_enu_m[2] + (grid.surface[::step, ::step].astype(float) + 1.0) * grid.cell_m
    return (top_enu_z + frame.origin.alt_amsl_m).T, grid.cell_m * step


def bounds_deg(grid, frame: EnuFrame) -> list[float]:
    """``[south, west, north, east]`` of the box holding the grid's four corners (degrees)."""
    nx, ny, _ = grid.shape
    x0, y0, _ = grid.origin_enu_m
    x1, y1 = x0 + nx * grid.cell_m, y0 + ny * grid.cell_m
    corners = frame.to_geodetic(np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x0, y1, 0.0], [x1, y1, 0.0]]))
    return [float(corners[:, 0].min()), float(corners[:, 1].min()), float(corners[:, 0].max()),
            float(corners[:, 1].max())]


def _printable(text: str) -> str:
    return "".join(c for c in str(text) if c.isprintable())[:80]  # a request's or a file's text: the page takes no other


def zone_on_map(event, grid, frame: EnuFrame) -> dict:
    """A no-fly zone event (:class:`gcs.flight.events.FlightEvent` of kind ZONE) as the page draws it: its
    outline in (lat, lon), thinned to MAX_VERTICES."""
    enu = np.asarray(event.zone_outline(grid, frame), dtype=float)
    step = max(1, math.ceil(len(enu) / MAX_VERTICES))
    pts = enu[::step]
    lla = frame.to_geodetic(np.column_stack([pts[:, 0], pts[:, 1], np.zeros(len(pts))]))
    return {"name": _printable(event.name), "kind": "exclusion",
            "outline": [[round(float(lat), 7), round(float(lon), 7)] for lat, lon, _ in lla]}


#: Vertices of a cylinder's outline on the map.
CIRCLE_VERTICES = 48


def zone_dict(zone, name: str | None = None) -> dict:
    """A zone (:class:`gcs.maps.zones.Zone`: of the service's zone files, or of a fence uploaded to a vehicle) as
    the page draws it: its kind (``exclusion``: no-fly, ``inclusion``: a fence to stay in) and its outline in
    (lat, lon), a cylinder as a CIRCLE_VERTICES-gon, thinned to MAX_VERTICES; ``name`` before its own."""
    if zone.is_cylinder:
        lat0, lon0 = zone.centre
        a = np.linspace(0.0, 2 * np.pi, CIRCLE_VERTICES, endpoint=False)
        ring = np.column_stack([zone.radius_m * np.sin(a), zone.radius_m * np.cos(a), np.zeros_like(a)])
        outline = EnuFrame(GeoPoint(float(lat0), float(lon0), 0.0)).to_geodetic(ring)[:, :2]
    else:
        outline = np.asarray(zone.outline, dtype=float)
    outline = outline[::max(1, math.ceil(len(outline) / MAX_VERTICES))]
    return {"name": _printable(f"{name}: {zone.name}" if name else zone.name), "kind": zone.kind.value,
            "outline": [[round(float(lat), 7), round(float(lon), 7)] for lat, lon in outline]}


def map_message(flight_id: str, grid, frame: EnuFrame, zones=(), ground_amsl_m: np.ndarray | None = None) -> dict:
    """The map of one flight: its plan's ``grid`` placed by ``frame`` (its ground ``ground_amsl_m`` when
    known finer: :func:`ground_heights`), and ``zones`` (outlines from :func:`zone_on_map` and :func:`zone_dict`;
    the newest MAX_ZONES)."""
    heights, sample_m = ground_heights(grid, frame, ground_amsl_m=ground_amsl_m)
    return {"flight": flight_id, "bounds_deg": [round(v, 7) for v in bounds_deg(grid, frame)],
            "cell_m": sample_m, "heights_amsl_m": np.round(heights, 1).tolist(),
            "zones": list(zones)[-MAX_ZONES:]}
