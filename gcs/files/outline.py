"""A polygon outline read from a file (zones, fence polygons of a plan): three distinct vertices at
least and simple (no edge crossing another), as PX4's fence check and our zone grid both need."""

from __future__ import annotations

from shapely import validation
from shapely.geometry import Polygon


def check_outline(outline_latlon: tuple[tuple[float, float], ...], where: str = "") -> None:
    """ValueError (naming ``where`` first, if given) unless ``outline_latlon`` ((latitude, longitude) pairs, degrees) has
    three distinct vertices and does not cross itself."""
    at = f"{where}: " if where else ""
    distinct = len(set(outline_latlon))
    if distinct < 3:
        raise ValueError(f"{at}a polygon needs 3 distinct vertices, it has {distinct}")
    poly = Polygon([(lon, lat) for lat, lon in outline_latlon])
    if not poly.is_valid:
        raise ValueError(f"{at}the polygon is not simple ({validation.explain_validity(poly)})")
