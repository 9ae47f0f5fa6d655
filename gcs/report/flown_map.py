"""A flight over real ground, read back from its own ``flight.tlog``: every vehicle's positions as the
vehicles reported them (GLOBAL_POSITION_INT), the samples that lie in a zone, and ``map.png``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np
import shapely

from gcs.maps.exports import zone_ring_lonlat
from gcs.maps.scenario import MapScenario
from gcs.maps.zones import AltitudeRef, Zone, ZoneKind
from gcs.report.map_report import map_figure
from gcs.vehicles.tlog_positions import tlog_positions


@dataclass(frozen=True)
class FlownZones:
    """Per vehicle (system id) its samples ``(N, 3)`` lat_deg, lon_deg, alt_amsl_m from the tlog; per zone
    the samples of any vehicle in the air inside it (no clearance)."""

    tracks: dict[int, np.ndarray]
    inside: dict[str, int]


def _in_zone(ms: MapScenario, z: Zone, lla: np.ndarray) -> np.ndarray:
    ring = shapely.Polygon(zone_ring_lonlat(z))
    inside = shapely.contains_xy(ring, lla[:, 1], lla[:, 0])
    if not z.full_height:
        ground = 0.0
        if z.ref is AltitudeRef.AGL:
            ground = np.array([ms.area.ground_amsl_m[c] if (c := ms.area.column_of(a, b)) else np.nan
                               for a, b, _ in lla])
        lo = -np.inf if z.floor_m is None else ground + z.floor_m
        hi = np.inf if z.ceiling_m is None else ground + z.ceiling_m
        inside &= (lla[:, 2] >= lo) & (lla[:, 2] <= hi)
    return ~inside if z.kind is ZoneKind.INCLUSION else inside


def flown_zones(ms: MapScenario, tlog: FsPath, near_ground_m: float = 2.0) -> FlownZones:
    """What the tlog says was flown, and how many samples in the air lay inside each zone."""
    tracks = tlog_positions(tlog)
    inside = {z.name: 0 for z in ms.zones}
    for lla in tracks.values():
        airborne = lla[:, 2] - lla[0, 2] > near_ground_m
        for z in ms.zones:
            inside[z.name] += int((_in_zone(ms, z, lla) & airborne).sum())
    return FlownZones(tracks, inside)


def write_flown_map(out: FsPath, ms: MapScenario) -> tuple[FlownZones, list[str]]:
    """``map.png`` of the flight in ``out`` (its ``flight.tlog``) over the DEM with the zones; summary lines."""
    fz = flown_zones(ms, out / "flight.tlog")
    tracks = {f"vehicle {k} flown": ms.area.frame.from_geodetic(v) for k, v in fz.tracks.items() if len(v)}
    if tracks:
        map_figure(out / "map.png", ms, tracks, f"{ms.name}: flown tracks (from flight.tlog), no-fly zones (red)")
    n = sum(len(v) for v in fz.tracks.values())
    lines = [f"zone {name!r}: {k} of {n} positions in flight.tlog inside it: {'ok' if k == 0 else 'ENTERED'}"
             for name, k in fz.inside.items()]
    return fz, lines + (["map.png: the flown tracks over the DEM with the zones"] if tracks else [])
