"""No-fly zones and geofences: polygons and cylinders in latitude and longitude, with an optional floor
and ceiling (AMSL or above the ground), read from GeoJSON or a QGroundControl ``.plan`` geoFence.

GeoJSON: a FeatureCollection (or one Feature) of Polygon, MultiPolygon or Point features; a Point is a
cylinder of ``properties.radius_m``. Other properties, all optional: ``name``, ``kind`` (``exclusion``,
the default, or ``inclusion``), ``floor_m`` and ``ceiling_m``, ``altitude_ref`` (``amsl``, the
default, or ``agl``). A ``.plan`` geoFence has neither floor nor ceiling: its zones are full height.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

from shapely.geometry import Point, Polygon

from gcs.files.errors import FileFormatError
from gcs.files.input_file import read_text_file
from gcs.files.outline import check_outline


class ZoneKind(Enum):
    """Whether the zone keeps vehicles out (a no-fly zone) or in (an inclusion fence)."""

    EXCLUSION = "exclusion"
    INCLUSION = "inclusion"


class AltitudeRef(Enum):
    """What a zone's floor and ceiling are measured from."""

    AMSL = "amsl"
    AGL = "agl"


@dataclass(frozen=True)
class Zone:
    """One zone.

    Attributes:
        name: how messages name it.
        kind: exclusion or inclusion.
        outline: vertices ``((lat_deg, lon_deg), ...)`` of a polygon (not closed), or empty for a cylinder.
        centre: (lat_deg, lon_deg) of a cylinder, None for a polygon.
        radius_m: a cylinder's radius in metres (0 for a polygon).
        floor_m, ceiling_m: vertical limits (None: from the ground, to the sky), measured from ``ref``.
        ref: AMSL or above the ground.
    """

    name: str
    kind: ZoneKind
    outline: tuple[tuple[float, float], ...] = ()
    centre: tuple[float, float] | None = None
    radius_m: float = 0.0
    floor_m: float | None = None
    ceiling_m: float | None = None
    ref: AltitudeRef = AltitudeRef.AMSL

    @property
    def is_cylinder(self) -> bool:
        """True for a circle with a radius, False for a polygon."""
        return self.centre is not None

    @property
    def full_height(self) -> bool:
        """True when the zone has neither floor nor ceiling (as PX4's geofence zones)."""
        return self.floor_m is None and self.ceiling_m is None


def _latlon(v, where: str) -> tuple[float, float]:
    """A GeoJSON position ``[lon, lat, ...]`` checked, as (lat, lon)."""
    if not isinstance(v, (list, tuple)) or len(v) < 2:
        raise ValueError(f"{where}: {v!r} is not a [longitude, latitude] position")
    lon, lat = v[0], v[1]
    for name, x, lim in (("longitude", lon, 180), ("latitude", lat, 90)):
        if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x) or abs(x) > lim:
            raise ValueError(f"{where}: {name} {x!r} is not a number in -{lim}..{lim}")
    return float(lat), float(lon)


def _metres(props: dict, key: str, where: str, positive: bool = False) -> float | None:
    v = props.get(key)
    if v is None:
        return None
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or (positive and v <= 0):
        raise ValueError(f"{where}: {key} {v!r} is not a {'positive ' if positive else ''}number of metres")
    return float(v)


def _zone_from_feature(f: dict, k: int) -> list[Zone]:
    if not isinstance(f, dict) or not isinstance(f.get("geometry"), dict):
        raise ValueError(f"feature {k}: not a GeoJSON feature with a geometry")
    props = f.get("properties") or {}
    if not isinstance(props, dict):
        raise ValueError(f"feature {k}: properties is not an object")
    name = props.get("name", f"zone {k}")
    if not isinstance(name, str) or not name.strip() or len(name) > 200:
        raise ValueError(f"feature {k}: name {name!r} is not a short text")
    where = f"feature {k} ({name!r})"
    try:
        kind = ZoneKind(str(props.get("kind", "exclusion")).lower())
        ref = AltitudeRef(str(props.get("altitude_ref", "amsl")).lower())
    except ValueError:
        raise ValueError(f"{where}: kind must be exclusion or inclusion, altitude_ref amsl or agl") from None
    floor, ceiling = _metres(props, "floor_m", where), _metres(props, "ceiling_m", where)
    if floor is not None and ceiling is not None and floor >= ceiling:
        raise ValueError(f"{where}: floor {floor:g} m is not below ceiling {ceiling:g} m")
    g = f["geometry"]
    gtype, coords = g.get("type"), g.get("coordinates")
    common = dict(kind=kind, floor_m=floor, ceiling_m=ceiling, ref=ref)
    if gtype == "Point":
        radius = _metres(props, "radius_m", where, positive=True)
        if radius is None:
            raise ValueError(f"{where}: a Point zone needs properties.radius_m (a cylinder)")
        return [Zone(name, centre=_latlon(coords, where), radius_m=radius, **common)]
    if gtype == "Polygon":
        rings = [coords]
    elif gtype == "MultiPolygon" and isinstance(coords, list):
        rings = coords
    else:
        raise ValueError(f"{where}: geometry {gtype!r} is not a Polygon, MultiPolygon or Point")
    out = []
    for r, poly in enumerate(rings):
        if not isinstance(poly, list) or not poly or not isinstance(poly[0], list):
            raise ValueError(f"{where}: polygon {r} has no outer ring")
        if len(poly) > 1:
            raise ValueError(f"{where}: polygon {r} has holes, which a fence cannot carry: split it")
        ring = [_latlon(v, where) for v in poly[0]]
        outline = tuple(ring[:-1] if len(ring) > 1 and ring[0] == ring[-1] else ring)
        zname = name if len(rings) == 1 else f"{name} part {r}"
        check_outline(outline, f"{where}" if len(rings) == 1 else f"{where} part {r}")
        out.append(Zone(zname, outline=outline, **common))
    return out


#: Feature roles of our own plan.geojson that are not zones.
_NOT_ZONES = ("track", "start", "goal")


def zones_from_geojson_text(text: str, source: str) -> list[Zone]:
    """The zones of a GeoJSON document; FileFormatError naming ``source`` and the feature."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise FileFormatError(f"{source}: not GeoJSON (not JSON: {e.msg} at line {e.lineno})") from None
    except RecursionError:
        raise FileFormatError(f"{source}: not GeoJSON (JSON nested too deeply)") from None
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        features = [doc]
    elif isinstance(doc, dict) and doc.get("type") == "FeatureCollection" and isinstance(doc.get("features"), list):
        features = doc["features"]
    else:
        raise FileFormatError(f"{source}: not GeoJSON (no FeatureCollection or Feature at the top)")
    out = []
    try:
        for k, f in enumerate(features):
            if isinstance(f, dict) and isinstance(f.get("properties"), dict) and f["properties"].get("role") in _NOT_ZONES:
                continue  # the tracks and endpoints of a plan.geojson we wrote: it reads back as its zones
            out.extend(_zone_from_feature(f, k))
    except (ValueError, TypeError) as e:
        raise FileFormatError(f"{source}: {e}") from None
    if not out:
        raise FileFormatError(f"{source}: holds no zones")
    return out


def zones_from_fence(fence, source: str) -> list[Zone]:
    """The zones of a fence item list (a ``.plan`` geoFence as MissionItems)."""
    from gcs.protocol.px4 import MAVLINK as M

    polygon = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: ZoneKind.INCLUSION,
               M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: ZoneKind.EXCLUSION}
    circle = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: ZoneKind.INCLUSION,
              M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: ZoneKind.EXCLUSION}
    out, i = [], 0
    try:
        while i < len(fence):
            it = fence[i]
            if it.command in polygon:
                n = int(it.params[0])
                verts = fence[i:i + n]
                outline = tuple((v.x / 1e7, v.y / 1e7) for v in verts)
                check_outline(outline, f"geoFence polygon {len([z for z in out if not z.is_cylinder])}")
                out.append(Zone(f"fence polygon {len(out)}", polygon[it.command], outline=outline))
                i += max(n, 1)
            elif it.command in circle:
                out.append(Zone(f"fence circle {len(out)}", circle[it.command], centre=(it.x / 1e7, it.y / 1e7),
                                radius_m=float(it.params[0])))
                i += 1
            else:
                raise ValueError(f"fence item {i}: command {it.command} is not a fence vertex or circle")
    except ValueError as e:
        raise FileFormatError(f"{source}: {e}") from None
    return out


def load_zones(path: Path | str) -> list[Zone]:
    """Zones from a GeoJSON file or from the geoFence of a QGroundControl ``.plan``."""
    p = Path(path)
    text = read_text_file(p, "zones file")
    if p.suffix.lower() == ".plan":
        from gcs.files.qgc_plan import parse_plan

        zones = zones_from_fence(parse_plan(text, str(p)).fence, str(p))
        if not zones:
            raise FileFormatError(f"{p}: the plan's geoFence holds no zones")
        return zones
    return zones_from_geojson_text(text, str(p))


def outline_lonlat(zone: Zone):
    """The zone as a shapely geometry in (lon, lat) degrees (a cylinder: its centre point)."""
    if zone.is_cylinder:
        return Point(zone.centre[1], zone.centre[0])
    return Polygon([(lon, lat) for lat, lon in zone.outline])
