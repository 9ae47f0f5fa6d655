"""``fm2gcs demo`` and ``fm2gcs fly``: plan a formation, fly it, record it, report it.

The paper's terrain is placed with its grid corner (cell (0, 0, 0), sea level) at
:data:`DEFAULT_ORIGIN`, a few km south-west of PX4 SITL's default home in Zurich.
"""

from __future__ import annotations

import asyncio
import json
import time
from contextlib import AsyncExitStack
from dataclasses import dataclass, replace
from pathlib import Path as FsPath

import numpy as np

from gcs.report.figures import draw_ground_and_level, plot_top_view, plt
from gcs.flight.fly import CANCELLED, FlightLog, FlightOptions, fly_formation, geodetic_waypoints
from gcs.report.formation_report import case_params, write_trajectories
from gcs.errors import LinkTimeout
from gcs.protocol.geo import EnuFrame, GeoPoint
from gcs.vehicles.link import MavlinkSocket
from gcs.vehicles.mission import waypoint_mission
from gcs.files.qgc_plan import Plan, save_plan
from gcs.vehicles.tlog import TlogWriter
from planner.formation import FormationParams, FormationPlan, plan_formation
from planner.grid import Grid
from planner.scenarios import PAPER_GOAL_IJK, PAPER_START_IJK, paper_scenario

DEFAULT_ORIGIN = GeoPoint(47.3800, 8.5200, 0.0)
DEMO_SPEED = 8.0


def plan_case(case: str = "case2", goal_ijk=PAPER_GOAL_IJK, start_ijk=PAPER_START_IJK) -> FormationPlan:
    """The paper's case (flight level 7 for case 2) on the paper's terrain, fast engine."""
    sc = paper_scenario()
    return plan_formation(sc.grid, tuple(start_ijk), tuple(goal_ijk), case_params(case))


def terrain_function(plan: FormationPlan, origin: GeoPoint):
    """``(lat, lon) -> ground AMSL m`` of the plan's grid placed at ``origin`` (for the simulator)."""
    frame = EnuFrame(origin)
    g = plan.grid
    top = g.origin_enu_m[2] + (g.surface.astype(float) + 1.0) * g.cell_m  # (nx, ny): top of the ground cell

    def ground(lat_deg: float, lon_deg: float) -> float:
        e, n, _ = frame.from_geodetic([lat_deg, lon_deg, 0.0])
        i = int(np.clip((e - g.origin_enu_m[0]) // g.cell_m, 0, g.shape[0] - 1))
        j = int(np.clip((n - g.origin_enu_m[1]) // g.cell_m, 0, g.shape[1] - 1))
        return float(top[i, j])

    return ground


def homes_under_start(plan: FormationPlan, origin: GeoPoint) -> tuple[GeoPoint, ...]:
    """A home on the ground under each vehicle's first position."""
    frame = EnuFrame(origin)
    g = plan.grid
    out = []
    for p in plan.initial_positions:
        enu = g.index_to_enu(p)
        ground = float(g.ground_top_m(np.rint(p)[None, :])[0])
        lat, lon, alt = frame.to_geodetic([enu[0], enu[1], ground])
        out.append(GeoPoint(float(lat), float(lon), float(alt)))
    return tuple(out)


@dataclass(frozen=True)
class FlightSummary:
    """The measures of a flight (formation phase: after every vehicle reached its start)."""

    max_tracking_error_m: float
    max_tracking_error_cells: float
    min_separation_m: float
    min_height_above_terrain_m: float
    all_landed_disarmed: bool
    aborted: str | None
    samples: int

    @property
    def ok(self) -> bool:
        """The flight completed and every vehicle is down and disarmed."""
        return self.aborted is None and self.all_landed_disarmed

    def lines(self, cell_m: float, safe_m: float) -> list[str]:
        """The one-screen summary."""
        ok = lambda b: "ok" if b else "FAILED"  # noqa: E731
        return [
            f"tracking error: worst {self.max_tracking_error_m:.1f} m = {self.max_tracking_error_cells:.2f} cells "
            f"(bound 1 cell): {ok(self.max_tracking_error_cells <= 1.0)}",
            f"least separation: {self.min_separation_m:.1f} m (safe {safe_m:g} m): {ok(self.min_separation_m >= safe_m)}",
            f"least height above the terrain: {self.min_height_above_terrain_m:.1f} m: "
            f"{ok(self.min_height_above_terrain_m > 0)}",
            f"every vehicle landed and disarmed: {ok(self.all_landed_disarmed)}",
            f"aborted: {self.aborted}" if self.aborted else f"completed, {self.samples} samples compared",
        ]


def summarize(log: FlightLog, plan: FormationPlan) -> FlightSummary:
    """Measures of a flight log against its plan."""
    t, flown, planned, inf = log.arrays()
    g = plan.grid
    sel = inf if inf.any() else np.ones(len(t), bool)
    f, p = flown[sel], planned[sel]
    if len(f) == 0:
        return FlightSummary(np.inf, np.inf, 0.0, 0.0, all(log.landed_disarmed), log.aborted, 0)
    err = np.linalg.norm(f - p, axis=2)
    n = f.shape[1]
    seps = [np.linalg.norm(f[:, a] - f[:, b], axis=1).min() for a in range(n) for b in range(a + 1, n)]
    idx = g.enu_to_index(f.reshape(-1, 3))
    ground = g.ground_top_m(np.clip(np.rint(idx), 0, np.array(g.shape) - 1))
    hat = f.reshape(-1, 3)[:, 2] - ground
    return FlightSummary(float(err.max()), float(err.max() / g.cell_m), float(min(seps) if seps else np.inf),
                         float(hat.min()), bool(log.landed_disarmed) and all(log.landed_disarmed), log.aborted,
                         int(sel.sum()))


def write_flight_report(out: FsPath, log: FlightLog, plan: FormationPlan, safe_m: float) -> list[FsPath]:
    """PNGs: planned against flown tracks over the terrain; altitude against the terrain and the level
    band; separation and tracking error over time."""
    t, flown, planned, inf = log.arrays()
    g = plan.grid
    files = []
    if len(t) == 0:
        return files
    fig, ax = plt.subplots(figsize=(10, 7))
    plot_top_view(ax, g, {f"{n} flown": flown[:, i] for i, n in enumerate(log.names)})
    for i, n in enumerate(log.names):
        tr = plan.trajectories[i].position_enu_m
        ax.plot(tr[:, 0], tr[:, 1], "--", color="k", lw=1)
    ax.plot([], [], "--", color="k", label="planned")
    ax.legend(fontsize=8)
    ax.set_title("planned (dashed) and flown tracks")
    fig.tight_layout()
    fig.savefig(out / "tracks.png", dpi=100)
    plt.close(fig)
    files.append(out / "tracks.png")
    level = plan.params.fm2.flight_level
    fig, axes = plt.subplots(len(log.names), 1, figsize=(10, 3 * len(log.names)), squeeze=False)
    for ax, i, n in zip(axes[:, 0], range(len(log.names)), log.names):
        idx = np.clip(np.rint(g.enu_to_index(flown[:, i])), 0, np.array(g.shape) - 1)
        draw_ground_and_level(ax, t, g.ground_top_m(idx), g, level.level_cells if level else None,
                              level.band_cells if level else 1)
        ax.plot(t, planned[:, i, 2], "--", color="k", lw=1, label="planned")
        ax.plot(t, flown[:, i, 2], color="tab:blue", lw=2, label=f"{n} flown")
        ax.set_xlabel("plan time (s; < 0: going to the start)")
        ax.set_ylabel("altitude (m)")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "altitude.png", dpi=100)
    plt.close(fig)
    files.append(out / "altitude.png")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    n = flown.shape[1]
    sep = np.min([np.linalg.norm(flown[:, a] - flown[:, b], axis=1) for a in range(n) for b in range(a + 1, n)], axis=0)
    a1.plot(t, sep, label="least separation (m)")
    a1.axhline(safe_m, color="r", ls=":", label="safe distance")
    for i, name in enumerate(log.names):
        a2.plot(t, np.linalg.norm(flown[:, i] - planned[:, i], axis=1), label=name)
    a2.axhline(g.cell_m, color="r", ls=":", label="1 cell")
    a2.set_ylabel("tracking error (m)")
    a2.set_xlabel("plan time (s)")
    for ax in (a1, a2):
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "separation_tracking.png", dpi=100)
    plt.close(fig)
    files.append(out / "separation_tracking.png")
    return files


def write_plan_files(out: FsPath, plan: FormationPlan, origin: GeoPoint) -> None:
    """``trajectories.csv`` (ENU) and one ``.plan`` of geodetic waypoints per vehicle."""
    write_trajectories(out, plan)
    frame = EnuFrame(origin)
    for name, tr in zip(plan.vehicle_names, plan.trajectories):
        pts = geodetic_waypoints(tr, frame)
        save_plan(Plan(waypoint_mission(pts, land=True)), out / f"waypoints_{name.replace(' ', '_')}.plan")
    (out / "origin.json").write_text(json.dumps({"grid_corner_lat_deg": origin.lat_deg,
                                                 "grid_corner_lon_deg": origin.lon_deg,
                                                 "grid_corner_alt_amsl_m": origin.alt_amsl_m,
                                                 "cell_m": plan.grid.cell_m}))


def start_run_folder(out, plan: FormationPlan, origin: GeoPoint, say) -> FsPath:
    """Say what was planned, create the run folder ``out`` and write the plan's files into it."""
    say(f"planned {len(plan.cycles)} cycles, {plan.trajectories[0].duration_s:.0f} s of flight, "
        f"in {plan.total_seconds:.1f} s")
    out = FsPath(out)
    out.mkdir(parents=True, exist_ok=True)
    write_plan_files(out, plan, origin)
    return out


async def fly_on_sockets(socks: list[MavlinkSocket], n_vehicles: int, plan: FormationPlan, origin: GeoPoint,
                         opts: FlightOptions, progress=None, log: FlightLog | None = None) -> FlightLog:
    """Wait until ``n_vehicles`` are heard on the open sockets (by system id), then fly the plan."""
    say = progress or (lambda m: None)
    end = time.monotonic() + 30.0
    while sum(len(s.vehicles) for s in socks) < n_vehicles:
        if time.monotonic() > end:
            raise LinkTimeout(f"heard {sum(len(s.vehicles) for s in socks)} of {n_vehicles} vehicles on "
                              f"{', '.join(str(s.spec) for s in socks)} within 30 s")
        await asyncio.sleep(0.1)
    links = sorted((v for s in socks for v in s.vehicles.values()), key=lambda v: v.system_id)[:n_vehicles]
    say(f"{len(links)} vehicles connected: system ids {[l.system_id for l in links]}")
    return await fly_formation(links, plan, EnuFrame(origin), opts, progress, log)


async def fly_and_record(urls: list[str], n_vehicles: int, plan: FormationPlan, origin: GeoPoint, opts: FlightOptions,
                         out: FsPath, progress=None, log: FlightLog | None = None) -> FlightLog:
    """Connect to ``n_vehicles`` over ``urls`` (one socket each; a listening one may carry several),
    fly, and record every packet to ``out/flight.tlog``."""
    with TlogWriter(out / "flight.tlog") as tlog:
        async with AsyncExitStack() as stack:
            socks = [await stack.enter_async_context(MavlinkSocket(u, tlog=tlog)) for u in urls]
            return await fly_on_sockets(socks, n_vehicles, plan, origin, opts, progress, log)


def run_demo(out: FsPath, speed: float = DEMO_SPEED, goal_ijk=PAPER_GOAL_IJK, progress=None,
             opts: FlightOptions | None = None) -> tuple[FlightSummary, list[str]]:
    """The main job: plan Case 2, fly it on three simulated vehicles, write the run folder."""
    from sim.server import SimConfig, Simulator, VehiclePorts

    say = progress or (lambda m: None)
    t0 = time.monotonic()
    say("planning Case 2 (flight level 7) on the paper's terrain")
    plan = plan_case("case2", goal_ijk)  # a plan refused writes nothing
    out = start_run_folder(out, plan, DEFAULT_ORIGIN, say)
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    opts = opts or FlightOptions(time_scale=speed, rate_hz=40.0,
                                 safe_distance_m=plan.params.safe_distance_cells * plan.grid.cell_m)

    async def run() -> FlightLog:
        with TlogWriter(out / "flight.tlog") as tlog:
            # the GCS socket first, on a port the OS picks; the simulated vehicles send to it
            async with MavlinkSocket("udpin://127.0.0.1:0", tlog=tlog) as sock:
                cfg = SimConfig(homes, tuple(VehiclePorts(0, sock.local_port, None, None) for _ in homes), speed=speed,
                                preflight_s=2.0, terrain=terrain_function(plan, DEFAULT_ORIGIN))
                async with Simulator(cfg):
                    say(f"simulator: {len(homes)} vehicles at {speed:g}x on the paper's terrain, under the start")
                    return await fly_on_sockets([sock], len(homes), plan, DEFAULT_ORIGIN, opts, say)

    log = asyncio.run(run())
    return report_flight(out, log, plan, opts, [f"wall time {time.monotonic() - t0:.0f} s (simulator at {speed:g}x)"])


def report_flight(out: FsPath, log: FlightLog, plan: FormationPlan, opts: FlightOptions,
                  extra_lines: list[str] = ()) -> tuple[FlightSummary, list[str]]:
    """Measure a flight, write its figures and ``summary.txt/json`` into ``out``; (summary, lines)."""
    summary = summarize(log, plan)
    write_flight_report(out, log, plan, opts.safe_distance_m)
    lines = [f"run folder {out}: flight.tlog, trajectories.csv, waypoints_*.plan, tracks.png, altitude.png, "
             f"separation_tracking.png, summary.json",
             *summary.lines(plan.grid.cell_m, opts.safe_distance_m), *extra_lines]
    (out / "summary.json").write_text(json.dumps({**summary.__dict__, "events": log.events}, indent=2, default=str))
    (out / "summary.txt").write_text("\n".join(lines) + "\n")
    return summary, lines


def run_fly(urls: list[str], out: FsPath, grid: Grid, start_ijk, goal_ijk, params: FormationParams,
            origin: GeoPoint = DEFAULT_ORIGIN, opts: FlightOptions = FlightOptions(),
            progress=None) -> tuple[FlightSummary, list[str]]:
    """``fm2gcs fly``: plan the formation over ``grid`` with its corner at ``origin``, fly it on the
    vehicles heard on ``urls`` (as many as the shape has), write the run folder."""
    say = progress or (lambda m: None)
    say(f"planning {params.shape.name} ({params.shape.n_vehicles} vehicles) from {tuple(start_ijk)} to {tuple(goal_ijk)}")
    plan = plan_formation(grid, tuple(start_ijk), tuple(goal_ijk), params)  # a plan refused writes nothing
    out = start_run_folder(out, plan, origin, say)
    opts = replace(opts, safe_distance_m=plan.params.safe_distance_cells * plan.grid.cell_m)
    log = FlightLog(plan.vehicle_names)
    try:
        asyncio.run(fly_and_record(urls, len(plan.vehicle_names), plan, origin, opts, out, progress, log))
    except KeyboardInterrupt:
        # asyncio.run cancelled the flight, which held and landed everyone first: report what was flown
        log.aborted = log.aborted or CANCELLED
    return report_flight(out, log, plan, opts)
