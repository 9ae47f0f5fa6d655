"""Plans for the service, never on its event loop: :func:`plan_job` runs in a worker process (the service's
process pool, or ``fm2gcs worker`` on the bus) and returns a JSON-ready dict."""

from __future__ import annotations

import time
from dataclasses import dataclass

from planner.errors import PlanningError


def plan_job(request: dict) -> dict:
    """Plan a :class:`gcs.service.schema.PlanRequest` (as a dict); ``{"error": ...}`` when it cannot be made."""
    from planner.fm2 import FlightLevel, FM2Params, plan
    from planner.scenarios import paper_scenario

    t0 = time.perf_counter()
    try:
        sc = paper_scenario(1 if request["scenario"] == "paper" else 2)
        level = request.get("flight_level")
        params = FM2Params(alpha=request.get("alpha", 1.0), flight_level=FlightLevel(level) if level else None)
        result = plan(sc.grid, tuple(request["start"]), tuple(request["goal"]), params)
    except PlanningError as e:
        return {"error": str(e)}
    path = result.path
    return {"scenario": request["scenario"], "cells": list(sc.grid.shape), "cell_m": sc.grid.cell_m,
            "length_m": round(path.length_m, 2), "points": len(path.points_ijk),
            "points_enu_m": [[round(float(v), 2) for v in p] for p in path.points_enu_m],
            "plan_s": round(time.perf_counter() - t0, 3)}


#: How far a flight to a place may go from the leader's home (metres).
MAX_PLACE_DISTANCE_M = 10_000.0


@dataclass(frozen=True)
class PlacedPlan:
    """A flight to a place, planned over its ground: the formation, where the grid's corner lies on the
    Earth, the fence items its zones give the vehicles, the zones (:class:`gcs.maps.zones.Zone`), and the
    ground at each grid column's centre (AMSL m, ``(nx, ny)``, for the map)."""

    plan: object
    origin: object
    fence: list
    zones: tuple
    ground_amsl_m: object = None


def formation_job(request: dict, ground: dict | None = None):
    """The formation of a :class:`gcs.service.schema.FlyRequest` (as a dict): over the paper's terrain, a
    :class:`planner.formation.FormationPlan`; to a place (``goal_geo``), over ``ground`` (``dem``: a file or
    None for flat ground at ``home``'s altitude; ``zones``: files; ``cell_m``; ``clearance_m``; ``home``:
    the leader's ``(lat, lon, alt AMSL)``), a :class:`PlacedPlan` from over the leader's home; or ``{"error":
    ...}`` when it cannot be made."""
    from gcs.errors import GcsError
    from gcs.flight.planning_pool import plan_processes
    from planner.formation import plan_formation
    from planner.scenarios import case_params, paper_scenario

    try:
        if request.get("goal_geo") is None:
            sc = paper_scenario()
            params = case_params(request["case"], followers=request["followers"])
            return plan_formation(sc.grid, tuple(request["start"]), tuple(request["goal"]), params,
                                  workers=plan_processes())
        return _to_a_place(request, ground)
    except (PlanningError, ValueError, GcsError) as e:
        return {"error": str(e)}


def _to_a_place(request: dict, ground: dict) -> PlacedPlan:
    """The request's shape (else the cases' for the followers), at a flight level of the goal's height above the ground (in
    cells, at least 2), at the paper's constant speed (Case 2's slow-down to hold the level took the
    Zurich flight from 513 s to 2084 s): FM² alone keeps as far from the ground as the grid lets it, a
    median 188 m up where the goal asked for 40 (``fm2gcs fly --goal`` does so unless given
    ``--flight-level``)."""
    from gcs.files.shape_spec import parse_shape
    from gcs.flight.planning_pool import plan_processes
    from gcs.maps.scenario import GeoEndpoint, MapOptions, explain_plan_failure, map_scenario
    from gcs.maps.zone_grid import fence_items
    from planner.fm2 import FlightLevel, FM2Params
    from planner.formation import FormationParams, plan_formation
    from planner.scenarios import shape_for

    lat, lon, agl = request["goal_geo"]
    home_lat, home_lon, home_alt = ground["home"]
    from pyproj import Geod

    away_m = float(Geod(ellps="WGS84").inv(home_lon, home_lat, lon, lat)[2])
    if away_m > MAX_PLACE_DISTANCE_M:  # before a grid is made: one over tens of km would not fit the memory
        raise ValueError(f"goal_geo is {away_m / 1000:.1f} km from the leader's home (at most "
                         f"{MAX_PLACE_DISTANCE_M / 1000:g} km)")
    cell_m = ground["cell_m"]
    size = request.get("size_m")
    opts = MapOptions(cell_m=cell_m, headroom_m=max(MapOptions.headroom_m, agl + 3 * cell_m),
                      clearance_m=ground["clearance_m"], size_m=tuple(size) if size else None)
    ms = map_scenario(ground["dem"], GeoEndpoint(home_lat, home_lon, agl), GeoEndpoint(lat, lon, agl), opts,
                      list(ground["zones"]), flat_ground_amsl_m=None if ground["dem"] else home_alt)
    level = FlightLevel(max(2, int(round(agl / cell_m))))
    shape = parse_shape(request["shape"], cell_m) if request.get("shape") else shape_for(request["followers"])
    params = FormationParams(shape, fm2=FM2Params(flight_level=level),
                             level_slowdown_gain=0.0)
    try:
        plan = plan_formation(ms.zoned.grid, ms.start_ijk, ms.goal_ijk, params, workers=plan_processes())
    except PlanningError as e:
        raise explain_plan_failure(ms, e) from None
    fence, _ = fence_items(list(ms.zones))
    return PlacedPlan(plan, ms.area.origin, fence, tuple(ms.zones), ms.area.ground_amsl_m)
