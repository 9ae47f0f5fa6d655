"""The page's ground: a flight's map message off the bus (:mod:`gcs.service.map_message`), checked as hostile,
and its hillshade rendered here as a grey PNG (numpy and zlib: no image library, nothing from the internet).

A map message is checked whole: bounds on the Earth and at most MAX_SPAN_DEG across, a rectangular height
array of at most MAX_SIDE a side with finite heights, at most MAX_ZONES zones of at most MAX_VERTICES finite
vertices each; anything else is a ValueError (the view drops and counts it).
"""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np

MAX_SIDE = 256
MAX_SPAN_DEG = 1.0
MAX_ZONES = 100
MAX_VERTICES = 1000
#: The light of the hillshade: from the north-west, 45 degrees up (the cartographers' convention).
SUN_AZIMUTH_DEG, SUN_ALTITUDE_DEG = 315.0, 45.0


def _number(v, low: float, high: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not low <= v <= high:
        raise ValueError("bad number")
    return float(v)


def _name(v) -> str:
    if not (isinstance(v, str) and len(v) <= 80 and v.isprintable()):
        raise ValueError("bad name")
    return v


def checked_map(doc) -> dict:
    """``{"flight", "bounds_deg", "cell_m", "heights", "zones"}`` of a map message (``heights``: float array
    shape ``(ny, nx)``, rows south to north); ValueError on any bad field."""
    if not isinstance(doc, dict):
        raise ValueError("not an object")
    b = doc.get("bounds_deg")
    if not (isinstance(b, list) and len(b) == 4):
        raise ValueError("bad bounds")
    south, west, north, east = (_number(b[0], -90, 90), _number(b[1], -180, 180), _number(b[2], -90, 90),
                                _number(b[3], -180, 180))
    if not (south < north <= south + MAX_SPAN_DEG and west < east <= west + MAX_SPAN_DEG):
        raise ValueError("bounds not a box of at most 1 degree")
    rows = doc.get("heights_amsl_m")
    if not (isinstance(rows, list) and 2 <= len(rows) <= MAX_SIDE and all(isinstance(r, list) for r in rows)):
        raise ValueError("bad heights")
    width = len(rows[0])
    if not 2 <= width <= MAX_SIDE or any(len(r) != width for r in rows):
        raise ValueError("heights not a rectangle")
    heights = np.array([[_number(v, -1000.0, 10_000.0) for v in r] for r in rows], dtype=float)
    zones = doc.get("zones", [])
    if not (isinstance(zones, list) and len(zones) <= MAX_ZONES):
        raise ValueError("bad zones")
    out_zones = []
    for z in zones:
        if not isinstance(z, dict) or z.get("kind") not in ("exclusion", "inclusion"):
            raise ValueError("bad zone")
        pts = z.get("outline")
        if not (isinstance(pts, list) and 3 <= len(pts) <= MAX_VERTICES):
            raise ValueError("bad outline")
        outline = []
        for p in pts:
            if not (isinstance(p, list) and len(p) == 2):
                raise ValueError("bad vertex")
            outline.append([_number(p[0], -90, 90), _number(p[1], -180, 180)])
        out_zones.append({"name": _name(z.get("name", "")), "kind": z["kind"], "outline": outline})
    return {"flight": _name(doc.get("flight", "")), "bounds_deg": [south, west, north, east],
            "cell_m": _number(doc.get("cell_m"), 0.01, 10_000.0), "heights": heights, "zones": out_zones}


def ground_under(checked: dict, lat_deg: float, lon_deg: float) -> float | None:
    """The map's ground (AMSL m) at the sample nearest a point, or None outside its box (``checked``: a
    :func:`checked_map` result)."""
    south, west, north, east = checked["bounds_deg"]
    if not (south <= lat_deg <= north and west <= lon_deg <= east):
        return None
    h = checked["heights"]
    r = min(int((lat_deg - south) / (north - south) * h.shape[0]), h.shape[0] - 1)
    c = min(int((lon_deg - west) / (east - west) * h.shape[1]), h.shape[1] - 1)
    return float(h[r, c])


#: Ground whose 95th-percentile slope is under this is drawn with its slopes raised to it, at most MAX_EXAGGERATION
#: times (Zurich's SRTM at 15 m: about 0.15; the paper's hills: over 0.5, drawn as they are).
GENTLE_SLOPE, MAX_EXAGGERATION = 0.5, 4.0


def hillshade(heights: np.ndarray, cell_m: float) -> np.ndarray:
    """Grey levels 0..255, uint8 shape ``(ny, nx)`` as ``heights`` (rows south to north): how much of the sun
    (SUN_AZIMUTH_DEG, SUN_ALTITUDE_DEG) each sample's slope faces; gentle ground (most slopes under
    GENTLE_SLOPE) drawn steeper, up to MAX_EXAGGERATION, so that its shape shows."""
    dz_dy, dz_dx = np.gradient(np.asarray(heights, dtype=float), cell_m)  # rows: north, columns: east
    steep = float(np.percentile(np.hypot(dz_dx, dz_dy), 95))
    z = float(np.clip(GENTLE_SLOPE / max(steep, 1e-9), 1.0, MAX_EXAGGERATION))
    dz_dx, dz_dy = dz_dx * z, dz_dy * z
    az, alt = math.radians(SUN_AZIMUTH_DEG), math.radians(SUN_ALTITUDE_DEG)
    sun = np.array([math.sin(az) * math.cos(alt), math.cos(az) * math.cos(alt), math.sin(alt)])  # east, north, up
    normal = np.stack([-dz_dx, -dz_dy, np.ones_like(dz_dx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    light = np.clip(normal @ sun, 0.0, 1.0)
    return np.round(60 + 195 * light).astype(np.uint8)  # never black: the tracks drawn over it stay readable


def grey_png(grey: np.ndarray) -> bytes:
    """An 8-bit greyscale PNG of ``grey`` (uint8, shape ``(rows, columns)``, first row on top)."""
    rows, cols = grey.shape

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    raw = b"".join(b"\x00" + grey[r].tobytes() for r in range(rows))  # filter type 0 on every row
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


def map_png(checked: dict) -> bytes:
    """The hillshade of a :func:`checked_map`, north up."""
    return grey_png(np.ascontiguousarray(hillshade(checked["heights"], checked["cell_m"])[::-1]))
