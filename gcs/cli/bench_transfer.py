"""``fm2gcs bench transfer``: how long the spread-out to the formation's starts and the landing take, for
3, 10 and 30 vehicles standing in the layouts people start PX4 SITL in (a line 20 m apart, a line 5 m
apart, all at one spot), against the slowest vehicle's own transfer had it flown alone.

The spread-out is the one an offboard flight streams (:func:`gcs.flight.spread.plan_spread_out`: the streamer follows
its legs on the vehicles' clock, waiting only where a vehicle lags), over flat ground as under PX4 SITL;
the formation is the one the cases fly with that many vehicles (:func:`planner.scenarios.shape_for`),
its leader 60 m north of the first home at 60 m. The landing is PX4's (and the simulator's) descent law
from that height: ``MPC_Z_V_AUTO_DN`` above ``MPC_LAND_ALT1``, ``MPC_LAND_SPEED`` below ``MPC_LAND_ALT2``,
then ``COM_DISARM_LAND`` on the ground.
"""

from __future__ import annotations

import time

import numpy as np

#: The layouts: name and the homes' spacing east of the first (0: all at one spot).
LAYOUTS = (("line 20 m apart", 20.0), ("line 5 m apart", 5.0), ("all at one spot", 0.0))
VEHICLES = (3, 10, 30)
CELL_M = 15.0  # the paper's grid
SAFE_M = 30.0  # the paper's safe distance (2 cells), as the flights plan it
CLEARANCE_M = CELL_M  # the plan's clearance over the ground (1 cell)
TAKEOFF_M = 10.0
LEADER_START_ENU = (0.0, 60.0, 60.0)


def formation_starts_enu(n: int) -> np.ndarray:
    """``(n, 3)`` the starts of an ``n``-vehicle formation heading north, leader first (flat ground, z up)."""
    from planner.scenarios import shape_for

    offsets = shape_for(n - 1).offsets_cells * CELL_M  # (forward, left, up)
    lead = np.array(LEADER_START_ENU)
    followers = lead[None, :] + np.column_stack([-offsets[:, 1], offsets[:, 0], offsets[:, 2]])
    return np.vstack([lead, followers])


def landing_params() -> dict:
    """PX4's defaults of the parameters :func:`landing_s` reads."""
    from gcs.protocol.px4 import PX4_PARAMS

    return {k: PX4_PARAMS[k][0] for k in ("MPC_Z_V_AUTO_DN", "MPC_LAND_SPEED", "MPC_LAND_ALT1", "MPC_LAND_ALT2",
                                          "COM_DISARM_LAND")}


def landing_s(height_m: float, params: dict) -> float:
    """Seconds from ``height_m`` over the ground to disarmed, under PX4's landing speed law (``params``:
    MPC_Z_V_AUTO_DN, MPC_LAND_SPEED, MPC_LAND_ALT1, MPC_LAND_ALT2, COM_DISARM_LAND)."""
    fast, slow = params["MPC_Z_V_AUTO_DN"], params["MPC_LAND_SPEED"]
    alt1, alt2 = params["MPC_LAND_ALT1"], params["MPC_LAND_ALT2"]
    h = np.linspace(0.0, height_m, 4001)
    v = np.where(h <= alt2, slow, np.where(h >= alt1, fast, slow + (fast - slow) * (h - alt2) / max(alt1 - alt2, 1e-9)))
    return float(np.trapezoid(1.0 / v, h)) + params["COM_DISARM_LAND"]


def one_layout(n: int, spacing_m: float) -> dict:
    """The spread-out of ``n`` vehicles from homes ``spacing_m`` apart in a line (0: one spot)."""
    from gcs.flight.spread import (NEAR_GROUND_M, SAFE_MARGIN_M, alone_transfer_s, highest_z_m, least_separation_above_ground,
                                   plan_spread_out, spread_trajectories)
    from gcs.flight.transfer import TransferLimits

    starts = formation_starts_enu(n)
    ups = np.column_stack([np.arange(n) * spacing_m, np.zeros(n), np.full(n, TAKEOFF_M)])
    under = np.maximum(ups[:, 2], CLEARANCE_M)  # the plan's clearance over flat ground
    floors = np.maximum(starts[:, 2], under)
    limits = TransferLimits()
    t0 = time.perf_counter()
    legs = plan_spread_out(ups, starts, floors, SAFE_M + SAFE_MARGIN_M, limits, low_allowed=np.ones(n, bool),
                           under_floors_z_m=under)
    plan_s = time.perf_counter() - t0
    trajs = spread_trajectories(legs)
    spread_s = float(trajs[0].t_s[-1])
    alone_s = max(alone_transfer_s(f, u, s, limits) for f, u, s in zip(floors, ups, starts))
    sep = least_separation_above_ground(trajs, np.zeros(n))
    tops = np.array([highest_z_m(l) for l in legs])
    return {"vehicles": n, "layout_spacing_m": spacing_m, "spread_out_s": round(spread_s, 1),
            "alone_s": round(alone_s, 1), "spread_over_alone": round(spread_s / alone_s, 2),
            "highest_crossing_m": round(float(tops.max()), 1), "staggered": any(l[0].t0_s > 0 for l in legs),
            "least_separation_above_m": round(sep, 1) if np.isfinite(sep) else None,
            "separation_kept": bool(sep >= SAFE_M), "near_ground_m": NEAR_GROUND_M, "plan_ms": round(plan_s * 1000, 1)}


def bench_transfer(args) -> dict:
    """Every layout for 3, 10 and 30 vehicles, and the landing from the formation's height."""
    quiet = getattr(args, "json", False)
    params = landing_params()
    out: dict = {"benchmark": "transfer", "safe_m": SAFE_M, "limits": "transfer defaults (5 m/s across, 2.5 up, 1.2 down)",
                 "landing_s_from_60m": round(landing_s(LEADER_START_ENU[2], params), 1), "rows": []}
    for n in VEHICLES:
        for name, spacing in LAYOUTS:
            row = one_layout(n, spacing) | {"layout": name}
            out["rows"].append(row)
            if not quiet:
                print(f"{n:>2} vehicles, {name:<16}: spread-out {row['spread_out_s']:7.1f} s, alone {row['alone_s']:5.1f} s "
                      f"({row['spread_over_alone']:.2f}x), highest crossing {row['highest_crossing_m']:6.0f} m, least "
                      f"separation above 12 m {row['least_separation_above_m']} m, planned in "
                      f"{row['plan_ms']:.0f} ms", flush=True)
    out["targets"] = {"spread_le_1_3x_alone_everywhere": all(r["spread_over_alone"] <= 1.3 for r in out["rows"]),
                      "separation_kept_everywhere": all(r["separation_kept"] for r in out["rows"])}
    if not quiet:
        print(f"landing from {LEADER_START_ENU[2]:.0f} m (PX4's law, as the simulator flies it): "
              f"{out['landing_s_from_60m']} s")
        print("targets: " + ", ".join(f"{k} {v}" for k, v in out["targets"].items()))
    return out

