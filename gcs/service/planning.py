"""Plans for the service, never on its event loop: :func:`plan_job` runs in a worker process (the service's
process pool, or ``fm2gcs worker`` on the bus) and returns a JSON-ready dict."""

from __future__ import annotations

import time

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


def formation_job(request: dict):
    """The formation of a :class:`gcs.service.schema.FlyRequest` (as a dict) over the paper's terrain: a
    :class:`planner.formation.FormationPlan`, or ``{"error": ...}`` when it cannot be made."""
    from planner.formation import plan_formation
    from planner.scenarios import case_params, paper_scenario

    try:
        sc = paper_scenario()
        params = case_params(request["case"], followers=request["followers"])
        return plan_formation(sc.grid, tuple(request["start"]), tuple(request["goal"]), params)
    except (PlanningError, ValueError) as e:
        return {"error": str(e)}
