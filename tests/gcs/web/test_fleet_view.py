"""What the page is given, kept from the bus: hostile messages dropped and counted, never shown; every
collection bounded; trails as old as they should be."""

import json

import numpy as np

from gcs.web.fleet_view import MAX_TRAJECTORIES, MAX_TRAJECTORY_POINTS, TRAIL_S, FleetView


def _state(sysid=1, **kw) -> bytes:
    return json.dumps({"sysid": sysid, "lat_deg": 47.4, "lon_deg": 8.5, "alt_amsl_m": 500.0, "alt_rel_m": 12.0,
                       "armed": True, "mode": "OFFBOARD", "battery_remaining": 0.9, "velocity_ned_mps": [1, 0, 0],
                       **kw}).encode()


def test_a_vehicle_state_is_shown_and_its_trail_kept_for_its_last_minutes():
    v = FleetView(["a"])
    for k in range(1000):
        v.on_message("fm2gcs/a/vehicles/1/state", _state(lat_deg=47.4 + k * 1e-5), 1000.0 + k)
    snap = v.snapshot()["fleets"]["a"]
    assert snap["vehicles"][0]["mode"] == "OFFBOARD" and snap["vehicles"][0]["lat_deg"] == 47.4 + 999e-5
    trail = snap["trails"]["1"]
    assert len(trail) == TRAIL_S + 1 and trail[-1][0] == 47.4 + 999e-5
    for k in range(100):  # standing still: the trail does not grow
        v.on_message("fm2gcs/a/vehicles/2/state", _state(sysid=2), 2000.0 + k)
    assert len(v.snapshot()["fleets"]["a"]["trails"]["2"]) == 1


def test_hostile_states_are_dropped_and_counted():
    v = FleetView(["a"])
    bad = [_state(lat_deg=float("nan")), _state(lat_deg=1e300), _state(sysid=0), _state(sysid=True), _state(armed="yes"),
           _state(mode="x" * 100), _state(mode="a\nb"), _state(velocity_ned_mps=[1, 2]), b"{nope", b"\xff\xfe", b"[]",
           _state(sysid=2), b"[" * 100000 + b"]" * 100000]
    for payload in bad:
        v.on_message("fm2gcs/a/vehicles/1/state", payload, 1.0)
    v.on_message("fm2gcs/b/vehicles/1/state", _state(), 1.0)     # a fleet not on this page
    v.on_message("fm2gcs/a/nonsense", b"{}", 1.0)
    v.on_message("x", b"{}", 1.0)
    assert v.snapshot()["fleets"]["a"]["vehicles"] == [] and v.counters["dropped"] == len(bad) + 3


def test_trajectories_are_bounded_thinned_and_cleared():
    v = FleetView(["a"])
    n = 50_000
    big = {"fleet": "b", "id": "t", "t_unix_s": list(range(n)), "lla": [[47.4, 8.5 + k * 1e-7, 500] for k in range(n)]}
    v.on_message("fm2gcs/b/trajectories/t", json.dumps(big).encode(), 1.0)
    (tr,) = v.snapshot()["trajectories"]
    assert len(tr["lla"]) <= MAX_TRAJECTORY_POINTS + 1 and tr["lla"][-1] == [47.4, 8.5 + (n - 1) * 1e-7, 500]
    v.on_message("fm2gcs/b/trajectories/t", b"", 1.0)
    assert v.snapshot()["trajectories"] == []
    small = {"fleet": "b", "id": "s", "t_unix_s": [0, 1], "lla": [[47.4, 8.5, 500], [47.4, 8.6, 500]]}
    for k in range(MAX_TRAJECTORIES + 10):
        v.on_message(f"fm2gcs/b/trajectories/s{k}", json.dumps(small).encode(), 1.0)
    assert len(v.snapshot()["trajectories"]) == MAX_TRAJECTORIES and v.counters["dropped"] == 10


def test_a_vehicle_over_its_flights_map_is_shown_at_its_height_above_that_ground():
    """The map's ground rises from 400 m (south) to 460 m (north): a vehicle at 500 m AMSL over its north
    end is 40 m above the ground there (60 m over the south end); off the map, or before one, no AGL."""
    from gcs.service.map_message import map_message
    from gcs.protocol.geo import EnuFrame, GeoPoint
    from planner.grid import grid_from_heightmap

    ground = np.repeat(np.linspace(0.0, 60.0, 40)[None, :], 30, axis=0)  # (nx, ny): rising to the north
    grid = grid_from_heightmap(ground, cell_m=10.0, nz=12)
    frame = EnuFrame(GeoPoint(47.4, 8.5, 400.0))
    v = FleetView(["a"])
    v.on_message("fm2gcs/a/vehicles/1/state", _state(lat_deg=47.4 + 390 / 111_200, lon_deg=8.5 + 150 / 75_300), 1.0)
    assert v.snapshot()["fleets"]["a"]["vehicles"][0]["agl_m"] is None  # no map yet: the page says above home
    v.on_message("fm2gcs/a/map", json.dumps(map_message("f1", grid, frame)).encode(), 2.0)
    north = v.snapshot()["fleets"]["a"]["vehicles"][0]["agl_m"]
    top = float(grid.ground_top_m(np.array([15, 39, 0]))) + 400.0
    assert abs(north - (500.0 - top)) < 1e-6 and 30.0 < north < 45.0
    v.on_message("fm2gcs/a/vehicles/1/state", _state(lat_deg=47.4 + 5 / 111_200, lon_deg=8.5 + 150 / 75_300), 3.0)
    assert 55.0 < v.snapshot()["fleets"]["a"]["vehicles"][0]["agl_m"] < 100.0
    v.on_message("fm2gcs/a/vehicles/1/state", _state(lat_deg=47.5), 4.0)
    assert v.snapshot()["fleets"]["a"]["vehicles"][0]["agl_m"] is None
