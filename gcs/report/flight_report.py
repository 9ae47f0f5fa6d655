"""The report of a flight: its measures against the plan, figures, and the summary files."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from gcs.files.atomic import write_text
from gcs.files.qgc_plan import Plan, save_plan
from gcs.flight.log import FlightLog
from gcs.flight.mission_flight import geodetic_waypoints
from gcs.flight.options import FlightOptions
from gcs.protocol.geo import EnuFrame, GeoPoint
from gcs.report.figures import draw_ground_and_level, plot_top_view, plt, save_png
from gcs.report.formation_report import write_trajectories
from gcs.report.replan_report import draw_replans, replan_lines, write_replans
from gcs.vehicles.mission import waypoint_mission
from planner.formation import FormationPlan
from gcs.flight.spread import NEAR_GROUND_M
from planner.metrics import least_separation

@dataclass(frozen=True)
class FlightSummary:
    """The measures of a flight, from what was flown (None: not measured, that phase was not reached).

    Tracking and height above the terrain are measured in the formation phase; separation over the
    whole flight, between vehicles both above the take-off zone (NEAR_GROUND_M over their homes).
    """

    max_tracking_error_m: float | None
    max_tracking_error_cells: float | None
    min_separation_m: float | None
    min_height_above_terrain_m: float | None
    all_landed_disarmed: bool
    aborted: str | None
    samples: int
    formation_samples: int
    end_states: list[str]

    @property
    def ok(self) -> bool:
        """The flight completed and every vehicle is down and disarmed."""
        return self.aborted is None and self.all_landed_disarmed

    def lines(self, names: list[str], cell_m: float, safe_m: float, bound_cells: float) -> list[str]:
        """The one-screen summary."""
        ok = lambda b: "ok" if b else "FAILED"  # noqa: E731
        out = []
        if self.max_tracking_error_m is None:
            out.append("tracking error: not measured (the formation phase was not reached)")
        else:
            out.append(f"tracking error: worst {self.max_tracking_error_m:.1f} m = {self.max_tracking_error_cells:.2f} "
                       f"cells (bound {bound_cells:g} cells): {ok(self.max_tracking_error_cells <= bound_cells)}")
        if self.min_separation_m is None:
            out.append("least separation: not measured (no two vehicles were above the take-off zone)")
        else:
            out.append(f"least separation, take-off to touch-down: {self.min_separation_m:.1f} m (safe {safe_m:g} m): "
                       f"{ok(self.min_separation_m >= safe_m)}")
        if self.min_height_above_terrain_m is not None:
            out.append(f"least height above the terrain in formation: {self.min_height_above_terrain_m:.1f} m: "
                       f"{ok(self.min_height_above_terrain_m > 0)}")
        out.append(f"every vehicle landed and disarmed: {ok(self.all_landed_disarmed)}")
        out += [f"  {n}: {st}" for n, st in zip(names, self.end_states)]
        out.append(f"aborted: {self.aborted}" if self.aborted else
                   f"completed, {self.formation_samples} formation samples compared ({self.samples} in all)")
        return out


def _separation_series(log: FlightLog, flown: np.ndarray) -> np.ndarray:
    """``(N,)`` least separation per sample between vehicles above the take-off zone."""
    homes = log.homes_z_m if log.homes_z_m is not None else np.full(flown.shape[1], -np.inf)
    return least_separation(flown, flown[..., 2] - homes[None, :] > NEAR_GROUND_M)


def summarize(log: FlightLog, plan: FormationPlan) -> FlightSummary:
    """Measures of a flight log against its plan."""
    t, flown, planned, inf = log.arrays()
    g = plan.grid
    landed = bool(log.landed_disarmed) and all(log.landed_disarmed)
    sep = _separation_series(log, flown) if len(t) else np.zeros(0)
    min_sep = float(sep.min()) if len(sep) and np.isfinite(sep.min()) else None
    if not inf.any():
        return FlightSummary(None, None, min_sep, None, landed, log.aborted, len(t), 0, list(log.end_states))
    f, p = flown[inf], planned[inf]
    err = float(np.linalg.norm(f - p, axis=2).max())
    cells = np.clip(g.enu_to_cell(f.reshape(-1, 3)), 0, np.array(g.shape) - 1)
    hat = f.reshape(-1, 3)[:, 2] - g.ground_top_m(cells)
    return FlightSummary(err, err / g.cell_m, min_sep, float(hat.min()), landed, log.aborted, len(t), int(inf.sum()),
                         list(log.end_states))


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
    draw_replans(ax, log)
    ax.legend(fontsize=8)
    ax.set_title("planned (dashed) and flown tracks")
    fig.tight_layout()
    save_png(fig, out / "tracks.png", 100)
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
    save_png(fig, out / "altitude.png", 100)
    plt.close(fig)
    files.append(out / "altitude.png")
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    n = flown.shape[1]
    sep = _separation_series(log, flown)
    a1.plot(t, sep, label="least separation (m)")
    a1.axhline(safe_m, color="r", ls=":", label="safe distance")
    for i, name in enumerate(log.names):
        a2.plot(t, np.linalg.norm(flown[:, i] - planned[:, i], axis=1), label=name)
    a2.axhline(g.cell_m, color="r", ls=":", label="1 cell")
    a2.set_ylabel("tracking error (m)")
    a2.set_xlabel("plan time (s)")
    for rec in log.replans:
        for ax in (a1, a2):
            ax.axvline(rec.t_s, color="0.4", ls="--", lw=1)
    for ax in (a1, a2):
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_png(fig, out / "separation_tracking.png", 100)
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
    # the ENU frame's origin; the grid's corner cell lies at grid_origin_enu_m in it (0, 0, 0 unless a DEM's grid)
    write_text(out / "origin.json", json.dumps({"frame_origin_lat_deg": origin.lat_deg,
                                                 "frame_origin_lon_deg": origin.lon_deg,
                                                 "frame_origin_alt_amsl_m": origin.alt_amsl_m,
                                                 "grid_origin_enu_m": list(plan.grid.origin_enu_m),
                                                 "cell_m": plan.grid.cell_m}))


def _clock_lines(log: FlightLog, opts: FlightOptions) -> list[str]:
    """The vehicles' clock as measured in flight (their time_boot_ms), against the time scale asked."""
    if log.time_scale is None:
        return []
    slow = log.time_scale < 0.9 * opts.time_scale
    return [f"vehicles' clock: {log.time_scale:.2f} s per wall second (time scale asked {opts.time_scale:g})"
            + ("; the setpoints followed their clock" if slow else "")]


def report_flight(out: FsPath, log: FlightLog, plan: FormationPlan, opts: FlightOptions,
                  extra_lines: list[str] = ()) -> tuple[FlightSummary, list[str]]:
    """Measure a flight, write its figures and ``summary.txt/json`` into ``out``; (summary, lines)."""
    summary = summarize(log, plan)
    write_flight_report(out, log, plan, opts.safe_distance_m)
    lines = [f"run folder {out}: flight.tlog, trajectories.csv, waypoints_*.plan, tracks.png, altitude.png, "
             f"separation_tracking.png, summary.json",
             *summary.lines(log.names, plan.grid.cell_m, opts.safe_distance_m, opts.max_tracking_cells),
             *replan_lines(log), *_clock_lines(log, opts), *extra_lines]
    write_replans(out, log)
    write_text(out / "summary.json", json.dumps({**summary.__dict__, "events": log.events,
                                                 "vehicle_time_scale": log.time_scale,
                                                 "replans": replan_lines(log)}, indent=2, default=str))
    write_text(out / "summary.txt", "\n".join(lines) + "\n")
    return summary, lines
