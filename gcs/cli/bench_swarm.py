"""``fm2gcs bench swarm``: a leader and 3 to 99 followers side by side, in one run.

Per formation size: the planner's cycle over the flat ground `fly --goal` grids under PX4 SITL's vehicles
(a block 60 m apart, a kilometre north, the flight level 3 cells up) and its cost a vehicle; the
spread-out from a field of homes in rows of ten, 5 m apart, to that plan's starts (planned and timed in
the vehicles' seconds, against the slowest vehicle alone); the landing from the formation's end (every
vehicle at once, PX4's descent law); and one ground station process streaming 20 Hz setpoints to that
many simulated vehicles (the simulator in another process) while it takes in all their telemetry: the
setpoints' period jitter and the station's CPU. Then a hundred's cycle over the paper's grid at twice its
resolution and over the 9.6 M-cell DEM grid (:data:`GRIDS`). The cycle is timed over the first TIMED_CYCLES
cycles (the widest windows), on one process and on every core (``plan_processes``, as ``fly`` plans); for a
hundred also over its whole plan, on every core.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np

#: The formation sizes (vehicles, the leader among them).
VEHICLES = (4, 16, 32, 64, 100)
#: Cycles timed per size (the first ones: the formation leaving its starts, the widest windows).
TIMED_CYCLES = 12
#: Seconds of streaming measured per size.
STREAM_S = 10.0
RATE_HZ = 20.0


def flat_ground_plan(n_vehicles: int, only_cycles: int | None = TIMED_CYCLES, workers: int = 1):
    """The plan `fly --goal 47.4067,8.5456,40 --shape block:N-1,60 --flight-level 3 --size-m 2400,3000` makes
    from the simulator's home over flat ground (``only_cycles``: its first cycles only; ``workers``: the
    processes a cycle's vehicles are split over)."""
    from gcs.files.shape_spec import parse_shape
    from gcs.maps.scenario import GeoEndpoint, MapOptions, map_scenario
    from planner.fm2 import FlightLevel, FM2Params
    from planner.formation import FormationParams, plan_formation

    ms = map_scenario(None, GeoEndpoint(47.397742, 8.545594, 40.0), GeoEndpoint(47.4067, 8.5456, 40.0),
                      MapOptions(headroom_m=200.0, size_m=(2400.0, 3000.0)), flat_ground_amsl_m=488.0)
    params = FormationParams(parse_shape(f"block:{n_vehicles - 1},60", ms.zoned.grid.cell_m),
                             fm2=FM2Params(flight_level=FlightLevel(3)))
    return plan_formation(ms.zoned.grid, ms.start_ijk, ms.goal_ijk, params, only_cycles=only_cycles, workers=workers)


#: The other grids a hundred is timed over (pt 1 of issue 25): the paper's at twice its resolution (7.5 m
#: cells, the block 45 m apart: 6 cells) and the 9.6 M-cell DEM grid of ``bench planner`` (5 m cells, 20 m
#: apart: 4 cells), corner to corner as there; the first TIMED_CYCLES cycles, Case 1's settings.
GRIDS = (("paper x2", 45.0), ("DEM 9.6 M cells", 20.0))


def grid_plan(name: str, n_vehicles: int = 100, only_cycles: int | None = TIMED_CYCLES, workers: int = 1):
    """The first cycles of a block of ``n_vehicles`` over one of :data:`GRIDS` (on ``workers`` processes)."""
    from dataclasses import replace

    from gcs.cli.bench_planner import dem_case
    from gcs.files.shape_spec import parse_shape
    from planner.formation import plan_formation
    from planner.scenarios import case_params, paper_scenario

    spacing_m = dict(GRIDS)[name]
    if name == "paper x2":
        sc = paper_scenario(2)
        grid, start, goal = sc.grid, sc.start_ijk, sc.goal_ijk
    else:
        (_, grid, start, goal), _ = dem_case()
    params = replace(case_params("case1"), shape=parse_shape(f"block:{n_vehicles - 1},{spacing_m:g}", grid.cell_m))
    return plan_formation(grid, tuple(start), tuple(goal), params, only_cycles=only_cycles, workers=workers)


def _whole_plan(fp) -> dict:
    """The whole plan's cycles and its mean cycle (every cycle, the first included) on the processes it had."""
    return {"whole_plan_cycles": len(fp.cycles),
            "whole_plan_cycle_ms_split": round(1000 * sum(c.seconds for c in fp.cycles) / len(fp.cycles), 1)}


def _whole_line(row: dict) -> str:
    return f"the whole plan {row['whole_plan_cycles']} cycles, {row['whole_plan_cycle_ms_split']:.1f} ms a cycle"


def machine_reference(reps: int = 5) -> dict:
    """This machine's speed now, for reading the planner's figures across runs (its speed moved by up to 2x
    within an hour on 2026-12-22): the best of ``reps`` of a first-order march over a fixed 20 x 20 x 10
    window (what each vehicle's cycle does, :func:`planner.eikonal.travel_time`; compiled by numba from
    fe29ce3 on, scikit-fmm's before) and of 10^6 additions in a Python loop (what the glue of a cycle is
    made of), in milliseconds."""
    from planner.eikonal import travel_time

    speed = np.random.default_rng(0).uniform(0.3, 1.0, (20, 20, 10))
    blocked = np.zeros(speed.shape, dtype=bool)
    marches, loops = [], []
    for rep in range(reps + 3):  # the first three warm the machine up (from idle, it ran 1.6x slower at first)
        t0 = time.perf_counter()
        travel_time(speed, (10, 10, 2), 15.0, blocked, order=1)
        march_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        total = 0
        for i in range(1_000_000):
            total += i
        if rep >= 3:
            marches.append(march_s)
            loops.append(time.perf_counter() - t0)
    return {"march_4000_cells_ms": round(1000 * min(marches), 3), "python_loop_ms": round(1000 * min(loops), 1)}


def _reference_line(when: str, ref: dict) -> str:
    return (f"this machine {when}: a 4000-cell march {ref['march_4000_cells_ms']:.2f} ms, 10^6 Python additions "
            f"{ref['python_loop_ms']:.0f} ms (read the planner's figures of two runs against these)")


def field_spread_out(starts_enu: np.ndarray, safe_m: float) -> dict:
    """The offboard spread-out from homes in rows of ten, 5 m apart, south and east of the leader's, to
    ``starts_enu (n, 3)`` (z above the ground), ``safe_m`` apart: its seconds, against the slowest alone, and
    its plan time."""
    from gcs.cli.bench_transfer import CLEARANCE_M, TAKEOFF_M
    from gcs.flight.spread import SAFE_MARGIN_M, alone_transfer_s, plan_spread_out, spread_trajectories
    from gcs.flight.transfer import TransferLimits

    n = len(starts_enu)
    k = np.arange(n)
    lead = starts_enu[0]
    ups = np.column_stack([lead[0] + (k % 10) * 5.0, lead[1] - (k // 10) * 5.0, np.full(n, TAKEOFF_M)])
    under = np.maximum(ups[:, 2], CLEARANCE_M)
    floors = np.maximum(starts_enu[:, 2], under)
    t0 = time.perf_counter()
    legs = plan_spread_out(ups, starts_enu, floors, safe_m + SAFE_MARGIN_M, TransferLimits(),
                           low_allowed=np.ones(n, bool), under_floors_z_m=under)
    plan_s = time.perf_counter() - t0
    took = spread_trajectories(legs)[0].t_s[-1]
    alone = max(alone_transfer_s(f, u, s) for f, u, s in zip(floors, ups, starts_enu))
    return {"spread_out_s": round(float(took), 1), "spread_over_alone": round(float(took / alone), 2),
            "spread_plan_s": round(plan_s, 2)}


def bench_swarm(args) -> dict:
    """Every size of :data:`VEHICLES`, side by side (see the module)."""
    from gcs.cli.bench import _stream_to_fleet
    from gcs.cli.bench_transfer import landing_params, landing_s
    from gcs.flight.planning_pool import plan_processes
    from planner.cycle_workers import MIN_VEHICLES

    quiet = getattr(args, "json", False)
    land = landing_params()
    processes = plan_processes()
    out: dict = {"benchmark": "swarm", "timed_cycles": TIMED_CYCLES, "rate_hz": RATE_HZ, "stream_s": STREAM_S,
                 "plan_processes": processes, "machine_at_start": machine_reference(), "rows": []}
    if not quiet:
        print(_reference_line("at the start", out["machine_at_start"]), flush=True)
    for n in VEHICLES:
        # the small sizes' cycles take milliseconds: the best of a few runs (a first run paid 2x its warm-up)
        runs = [flat_ground_plan(n) for _ in range(3 if n <= 16 else 1)]
        fp = min(runs, key=lambda p: p.per_cycle_seconds)
        g = fp.grid
        ground = float(g.ground_top_m(np.rint(fp.initial_positions[:1]))[0])  # flat
        starts = g.index_to_enu(fp.initial_positions) - np.array([0.0, 0.0, ground])  # above the ground
        ends_agl = g.index_to_enu(fp.cycles[-1].positions)[:, 2] - ground
        split = flat_ground_plan(n, workers=processes) if processes > 1 and n >= MIN_VEHICLES else fp
        whole = flat_ground_plan(n, only_cycles=None, workers=processes) if n == max(VEHICLES) else None
        row = {"vehicles": n, "cycle_ms": round(fp.per_cycle_seconds * 1000, 1),
               "ms_a_vehicle": round(fp.per_cycle_seconds * 1000 / n, 2),
               "cycle_ms_split": round(split.per_cycle_seconds * 1000, 1),
               **field_spread_out(starts, fp.params.safe_distance_cells * g.cell_m),
               "landing_s": round(landing_s(float(ends_agl.max()), land), 1)}
        if whole is not None:
            row |= _whole_plan(whole)
        stream = asyncio.run(_stream_to_fleet(n, STREAM_S, RATE_HZ))
        row |= {k: stream[k] for k in ("jitter_p50_ms", "jitter_p99_ms", "gcs_cpu_share_of_one_core",
                                       "setpoint_rate_per_vehicle_hz", "telemetry_received_per_s")}
        out["rows"].append(row)
        if not quiet:
            print(f"{n:>3} vehicles: cycle {row['cycle_ms']:6.1f} ms ({row['ms_a_vehicle']:.2f} ms a vehicle; "
                  f"{row['cycle_ms_split']:.1f} ms on {processes if n >= MIN_VEHICLES else 1} processes), "
                  f"spread-out {row['spread_out_s']:6.1f} s ({row['spread_over_alone']:.2f}x alone, planned in "
                  f"{row['spread_plan_s']:.1f} s), landing {row['landing_s']:.0f} s, setpoints "
                  f"{row['setpoint_rate_per_vehicle_hz']:.1f} Hz each, jitter p50 {row['jitter_p50_ms']:.2f} ms p99 "
                  f"{row['jitter_p99_ms']:.2f} ms, GCS CPU {row['gcs_cpu_share_of_one_core'] * 100:.0f}% of one core"
                  + (f"; {_whole_line(row)}" if "whole_plan_cycles" in row else ""), flush=True)
    from planner.errors import PlanningError

    out["grids"] = []
    for name, _ in GRIDS:
        try:
            fp, split = grid_plan(name), grid_plan(name, workers=processes)
            row = {"grid": name, "shape": list(fp.grid.shape), "vehicles": 100,
                   "cycle_ms": round(fp.per_cycle_seconds * 1000, 1),
                   "cycle_ms_split": round(split.per_cycle_seconds * 1000, 1),
                   **_whole_plan(grid_plan(name, only_cycles=None, workers=processes))}
        except PlanningError as e:  # a block that does not fit that map: said, the other rows kept
            row = {"grid": name, "vehicles": 100, "cycle_ms": None, "cycle_ms_split": None, "refused": str(e)}
        out["grids"].append(row)
        if not quiet:
            print(f"100 vehicles over the {name} grid: " + (
                f"cycle {row['cycle_ms']:6.1f} ms ({row['cycle_ms_split']:.1f} ms on {processes} processes); "
                f"{_whole_line(row)}" if row["cycle_ms"] else f"refused: {row['refused']}"), flush=True)
    out["machine_at_end"] = machine_reference()
    if not quiet:
        print(_reference_line("at the end", out["machine_at_end"]), flush=True)
    rows = {r["vehicles"]: r for r in out["rows"]}
    # the targets: as `fly` and `serve` plan on the ground, on every core (cycle_ms_split)
    out["targets"] = {"cycle_100_le_100ms": rows[100]["cycle_ms_split"] <= 100.0,
                      **{f"cycle_100_{g['grid'].lower().replace(' ', '_').replace('.', '')}_le_100ms":
                         g["cycle_ms_split"] is not None and g["cycle_ms_split"] <= 100.0 for g in out["grids"]},
                      "per_vehicle_cost_100_over_4": round(rows[100]["ms_a_vehicle"] / rows[4]["ms_a_vehicle"], 2),
                      "jitter_p99_100_le_10ms": rows[100]["jitter_p99_ms"] <= 10.0}
    if not quiet:
        print("targets: " + ", ".join(f"{k} {v}" for k, v in out["targets"].items()))
    return out
