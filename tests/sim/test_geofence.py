"""The simulated PX4's geofence: a fence uploaded as PX4 stores it, a vehicle flown into an exclusion
zone or out of an inclusion zone, and each GF_ACTION (geofence_params.c) taken once per breach."""

import math

import pytest

from gcs.maps.zone_grid import fence_items
from gcs.maps.zones import zones_from_geojson_text
from gcs.protocol.geo import NedFrame
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import FlightMode, TypeMask
from sim.autopilot import Autopilot
from sim.geofence import breached, fence_zones
from tests.sim.test_autopilot import DT, HOME, _airborne

FRAME = NedFrame(HOME)


def _latlon(n_m: float, e_m: float) -> tuple[float, float]:
    lat, lon, _ = FRAME.to_geodetic((n_m, e_m, 0.0))
    return float(lat), float(lon)


def _fence(text: str):
    return fence_items(zones_from_geojson_text(text, "z"))[0]


def _circle_ahead(kind="exclusion") -> str:
    lat, lon = _latlon(60.0, 0.0)
    return ('{"type": "Feature", "properties": {"radius_m": 20, "kind": "%s"}, '
            '"geometry": {"type": "Point", "coordinates": [%r, %r]}}' % (kind, lon, lat))


def _square(half_m: float, kind: str) -> str:
    corners = [_latlon(n, e) for n, e in ((-half_m, -half_m), (-half_m, half_m), (half_m, half_m), (half_m, -half_m))]
    ring = [[lon, lat] for lat, lon in corners + corners[:1]]
    return '{"type": "Feature", "properties": {"kind": "%s"}, "geometry": {"type": "Polygon", "coordinates": [%s]}}' % (
        kind, ring)


def test_the_fence_tests_are_pnpoly_and_great_circle_distance():
    zones = fence_zones(_fence(_square(50.0, "exclusion")) + _fence(_circle_ahead()))
    assert [(z.inclusion, len(z.vertices)) for z in zones] == [(False, 4), (False, 1)]
    assert breached(zones, *_latlon(0.0, 0.0)) is zones[0]
    assert breached(zones, *_latlon(60.0, 15.0)) is zones[1]
    assert breached(zones, *_latlon(60.0, 25.0)) is None
    inside = fence_zones(_fence(_square(50.0, "inclusion")))
    assert breached(inside, *_latlon(10.0, 10.0)) is None
    assert breached(inside, *_latlon(80.0, 0.0)) is inside[0]


def _fly_north_into_the_fence(action: int, fence_json: str) -> tuple[Autopilot, float]:
    """Airborne in offboard, setpoints streamed northward all along (as a formation flight's), into the fence."""
    ap, now = _airborne(20.0)
    ap.params["GF_ACTION"] = (action, ap.params["GF_ACTION"][1])
    ap.store_mission(M.MAV_MISSION_TYPE_FENCE, _fence(fence_json))
    ap.mode = ap.user_mode = FlightMode.OFFBOARD

    def step(now: float) -> None:
        target = (min(ap.kin.n_m + 5.0, 150.0), 0.0, -20.0)
        ap.offboard_local(TypeMask.POSITION, target, (0.0, 0.0, 0.0), math.nan, now)
        ap.tick(now, DT)

    while ap.fence_breach is None and ap.kin.n_m < 100.0 and ap.armed:
        now += DT
        step(now)
        assert now < 120
    for _ in range(int(5.0 / DT)):
        now += DT
        step(now)
    return ap, now


@pytest.mark.parametrize("action, mode", [(2, FlightMode.HOLD), (3, FlightMode.RETURN), (5, FlightMode.LAND)])
def test_a_breach_takes_the_gf_action(action, mode):
    ap, _ = _fly_north_into_the_fence(action, _circle_ahead())
    assert ap.mode is mode and ap.failsafe  # and the setpoints streamed on did not take it back to offboard
    assert (M.MAV_SEVERITY_CRITICAL, "Geofence breached: exclusion zone 0") in ap.texts
    if mode is FlightMode.HOLD:
        assert ap.kin.n_m < 60.0  # held before the zone's centre


def test_warning_and_none_only_say_so_or_nothing_and_terminate_drops_it():
    warn, _ = _fly_north_into_the_fence(1, _circle_ahead())
    assert not warn.failsafe and warn.mode is FlightMode.OFFBOARD and warn.kin.n_m > 60.0  # flew on through it
    assert sum("Geofence breached" in t for _, t in warn.texts) == 1  # once per breach
    none, _ = _fly_north_into_the_fence(0, _circle_ahead())
    assert not any("Geofence" in t for _, t in none.texts)
    term, _ = _fly_north_into_the_fence(4, _circle_ahead())
    assert not term.armed and "Flight termination active" in [t for _, t in term.texts]


def test_leaving_an_inclusion_fence_is_a_breach():
    ap, _ = _fly_north_into_the_fence(2, _square(40.0, "inclusion"))
    assert ap.mode is FlightMode.HOLD
    assert (M.MAV_SEVERITY_CRITICAL, "Geofence breached: inclusion zone 0") in ap.texts
