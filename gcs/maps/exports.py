"""A planned formation in the files users open elsewhere: KML for Google Earth (3-D tracks at absolute
altitudes, the zones), GeoJSON for a GIS (tracks, zones, start and goal), one QGroundControl ``.plan``
per vehicle with the geofence. Every file is written whole or not at all."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from gcs.files.atomic import atomic_path, write_text
from gcs.files.qgc_plan import Plan, save_plan
from gcs.maps.zone_grid import fence_items
from gcs.maps.zones import Zone
from gcs.protocol.geo import GeoPoint

KML_NS = "http://www.opengis.net/kml/2.2"
#: Vertices of a cylinder's outline in the exports.
CIRCLE_VERTICES = 72
#: Track colours (KML aabbggrr), one per vehicle in turn.
_KML_COLOURS = ("ff0000ff", "ffff0000", "ff00aa00", "ff00ffff", "ffff00ff", "ffffff00")


def zone_ring_lonlat(zone: Zone) -> list[tuple[float, float]]:
    """The zone's outline as a closed ring of (lon, lat); a cylinder as a polygon of CIRCLE_VERTICES."""
    if not zone.is_cylinder:
        ring = [(lon, lat) for lat, lon in zone.outline]
    else:
        lat0, lon0 = zone.centre
        a = np.linspace(0, 2 * math.pi, CIRCLE_VERTICES, endpoint=False)
        dlat = zone.radius_m * np.cos(a) / 111_132.0
        dlon = zone.radius_m * np.sin(a) / (111_320.0 * math.cos(math.radians(lat0)))
        ring = [(float(lon0 + x), float(lat0 + y)) for x, y in zip(dlon, dlat)]
    return ring + ring[:1]


def _zone_properties(z: Zone) -> dict:
    props = {"name": z.name, "kind": z.kind.value, "altitude_ref": z.ref.value}
    if z.floor_m is not None:
        props["floor_m"] = z.floor_m
    if z.ceiling_m is not None:
        props["ceiling_m"] = z.ceiling_m
    if z.is_cylinder:
        props["radius_m"] = z.radius_m
    return props


def geojson_document(tracks: dict[str, np.ndarray], zones: list[Zone], start: GeoPoint, goal: GeoPoint) -> dict:
    """A FeatureCollection: one LineString (lon, lat, alt AMSL) per track, the zones (polygons and
    cylinders as Points with ``radius_m``, as :mod:`gcs.maps.zones` reads them back), start and goal."""
    feats = []
    for name, lla in tracks.items():
        coords = [[round(float(lo), 8), round(float(la), 8), round(float(al), 2)] for la, lo, al in lla]
        feats.append({"type": "Feature", "properties": {"name": name, "role": "track", "altitude": "amsl_m"},
                      "geometry": {"type": "LineString", "coordinates": coords}})
    for z in zones:
        if z.is_cylinder:
            geom = {"type": "Point", "coordinates": [z.centre[1], z.centre[0]]}
        else:
            geom = {"type": "Polygon", "coordinates": [[list(p) for p in zone_ring_lonlat(z)]]}
        feats.append({"type": "Feature", "properties": {**_zone_properties(z), "role": "zone"}, "geometry": geom})
    for name, p in (("start", start), ("goal", goal)):
        feats.append({"type": "Feature", "properties": {"name": name, "role": name, "alt_amsl_m": round(p.alt_amsl_m, 2)},
                      "geometry": {"type": "Point", "coordinates": [p.lon_deg, p.lat_deg, round(p.alt_amsl_m, 2)]}})
    return {"type": "FeatureCollection", "features": feats}


def _el(parent, tag: str, text: str | None = None, **attrib):
    e = ET.SubElement(parent, f"{{{KML_NS}}}{tag}", attrib)
    if text is not None:
        e.text = text
    return e


def kml_document(tracks: dict[str, np.ndarray], zones: list[Zone], title: str) -> bytes:
    """A KML document: each track a 3-D LineString at absolute altitudes (AMSL), each zone a polygon
    (extruded to its ceiling when it has one)."""
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _el(root, "Document")
    _el(doc, "name", title)
    for k, colour in enumerate(_KML_COLOURS):
        st = _el(doc, "Style", id=f"track{k}")
        ls = _el(st, "LineStyle")
        _el(ls, "color", colour)
        _el(ls, "width", "3")
    st = _el(doc, "Style", id="zone")
    _el(_el(st, "PolyStyle"), "color", "660000ff")
    for k, (name, lla) in enumerate(tracks.items()):
        pm = _el(doc, "Placemark")
        _el(pm, "name", name)
        _el(pm, "styleUrl", f"#track{k % len(_KML_COLOURS)}")
        ls = _el(pm, "LineString")
        _el(ls, "altitudeMode", "absolute")
        _el(ls, "coordinates", " ".join(f"{lo:.8f},{la:.8f},{al:.2f}" for la, lo, al in lla))
    for z in zones:
        pm = _el(doc, "Placemark")
        _el(pm, "name", f"{z.name} ({z.kind.value})")
        _el(pm, "styleUrl", "#zone")
        poly = _el(pm, "Polygon")
        absolute = z.ceiling_m is not None and z.ref.value == "amsl"
        if absolute:
            _el(poly, "extrude", "1")
        _el(poly, "altitudeMode", "absolute" if absolute else "clampToGround")
        ring = _el(_el(poly, "outerBoundaryIs"), "LinearRing")
        alt = z.ceiling_m if absolute else 0.0
        _el(ring, "coordinates", " ".join(f"{lo:.8f},{la:.8f},{alt:.2f}" for lo, la in zone_ring_lonlat(z)))
    return ET.tostring(root, xml_declaration=True, encoding="UTF-8")


def write_exports(out: Path, tracks: dict[str, np.ndarray], zones: list[Zone], start: GeoPoint, goal: GeoPoint,
                  missions: dict[str, list], title: str) -> list[Path]:
    """Write ``plan.kml``, ``plan.geojson`` and ``<vehicle>.plan`` (its mission and the geofence) into
    ``out``; ``missions`` maps each vehicle's name to its mission items."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "plan.kml", out / "plan.geojson"]
    with atomic_path(files[0]) as tmp:
        tmp.write_bytes(kml_document(tracks, zones, title))
    write_text(files[1], json.dumps(geojson_document(tracks, zones, start, goal), indent=1))
    fence, _ = fence_items(zones)
    for name, items in missions.items():
        files.append(save_plan(Plan(items, fence, [], None), out / f"{name.replace(' ', '_')}.plan"))
    return files

