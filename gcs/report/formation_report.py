"""``fm2gcs reproduce case1|case2``: the paper's two formation cases, with figures and a table like Table 1."""

from __future__ import annotations

import logging
import json
import time
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from gcs.files.atomic import write_text
from gcs.report.figures import plot_profile, plot_top_view, plt, save_png
from planner.formation import Engine, FormationPlan, plan_formation, vehicle_speed_map
from planner.metrics import level_stats
from planner.route_geometry import arc_length, direction_xy
from planner.scenarios import PAPER_FLIGHT_LEVEL_CELLS, PAPER_GOAL_IJK, PAPER_START_IJK, case_params, paper_scenario

logger = logging.getLogger(__name__)

#: The paper's figures (Table 1 and the cases' totals), seconds.
PAPER_PER_CYCLE_S = {2: 2.10, 3: 2.35, 4: 2.58}
PAPER_TOTAL_S = {"case1": 130.6, "case2": 135.6}












def run_case(case: str, followers: int = 2, engine: Engine = Engine.FAST, progress=None,
             only_cycles: int | None = None) -> FormationPlan:
    """Plan one of the paper's cases on the paper's terrain."""
    sc = paper_scenario()
    return plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, case_params(case, followers, engine),
                          progress, only_cycles)


def time_cycles(case: str, followers: int, engine: Engine, cycles: int) -> tuple[float, str | None]:
    """Mean seconds per cycle over the first ``cycles`` cycles, and why the plan itself was refused
    (None if it was not): a refused plan is timed again with the separation check off, which
    changes no computation, only the refusal."""
    from dataclasses import replace

    from planner.formation import FormationError

    try:
        return run_case(case, followers, engine, only_cycles=cycles).per_cycle_seconds, None
    except FormationError as e:
        sc = paper_scenario()
        params = replace(case_params(case, followers, engine), safe_distance_cells=0.0)
        fp = plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, params, only_cycles=cycles)
        return fp.per_cycle_seconds, str(e)


def engines_worst_difference_cells(a: FormationPlan, b: FormationPlan) -> tuple[float, int]:
    """Worst distance between the two plans' vehicles at the same cycle, and that cycle (1-based);
    inf if they do not have the same number of cycles."""
    if len(a.cycles) != len(b.cycles):
        return float("inf"), min(len(a.cycles), len(b.cycles))
    d = np.linalg.norm(a.positions - b.positions, axis=2).max(axis=1)
    k = int(np.argmax(d))
    return float(d[k]), k + 1


@dataclass(frozen=True)
class CaseReport:
    """What ``reproduce`` measured."""

    case: str
    cycles: int
    fast_total_s: float
    faithful_total_s: float
    worst_engine_difference_cells: float
    per_cycle_s: dict
    lines: list


def _enu(fp: FormationPlan, pts_ijk: np.ndarray) -> np.ndarray:
    return fp.grid.index_to_enu(pts_ijk)


def _triangles(ax, fp: FormationPlan, k: int) -> None:
    c = fp.cycles[k]
    for pts, color, label in ((c.positions, "red", "vehicles"), (c.partial_goals, "lime", "partial goals")):
        e = _enu(fp, pts)
        ring = np.vstack([e, e[:1]])
        ax.plot(ring[:, 0], ring[:, 1], "-", color=color, lw=1.5, label=label if k == 0 else None)
        ax.plot(e[:, 0], e[:, 1], "o", color=color, ms=3)


def plot_frames(file: FsPath, fp: FormationPlan, frames: list[int], title: str, w_of: int | None = None) -> None:
    """Figures 8 and 10: frames of the formation (real triangle red, partial goals green) over the
    terrain, or over ``W`` of vehicle ``w_of`` at its height."""
    cols = min(3, len(frames))
    rows = int(np.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.2 * rows), squeeze=False)
    tracks = {n: _enu(fp, fp.positions[:, i]) for i, n in enumerate(fp.vehicle_names)}
    for ax, k in zip(axes.ravel(), frames):
        bg = None
        if w_of is not None:
            w = vehicle_speed_map(fp, k, w_of)
            layer = int(np.clip(np.rint(fp.cycles[k].positions[w_of, 2]), 0, fp.grid.shape[2] - 1))
            bg = w[:, :, layer]
        upto = {n: t[:k + 1] for n, t in tracks.items()}
        plot_top_view(ax, fp.grid, upto, background=bg, cmap="gray" if bg is not None else "terrain")
        _triangles(ax, fp, k)
        ax.set_title(f"t = {fp.cycles[k].t_s:.0f} s" + (f" (W of {fp.vehicle_names[w_of]}, layer {layer})" if bg is not None else ""),
                     fontsize=9)
    for ax in axes.ravel()[len(frames):]:
        ax.axis("off")
    axes[0, 0].legend(loc="lower right", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    save_png(fig, file, 100)
    plt.close(fig)


def ideal_tracks(fp: FormationPlan) -> list[np.ndarray]:
    """Each vehicle's ideal path (index space): the leader's FM² route, and for followers the route
    shifted by their nominal offsets (B = 1), at the leader's height or the terrain plus the level."""
    route = fp.leader_route
    s = arc_length(route)
    shape = fp.params.shape
    out = [route.copy()] if shape.has_leader else []
    level = fp.params.fm2.flight_level
    for k in range(shape.n_followers):
        pts = []
        for at, p in zip(s, route):
            xy = shape.partial_goals_xy(p[:2], direction_xy(route, s, at), np.ones(shape.n_followers))[k]
            ci = np.clip(np.rint(xy).astype(int), 0, np.array(fp.grid.shape[:2]) - 1)
            z = fp.grid.surface[ci[0], ci[1]] + level.level_cells if level is not None else p[2]
            pts.append([xy[0], xy[1], z + shape.offsets_cells[k, 2]])
        out.append(np.array(pts))
    return out


def plot_altitudes(file: FsPath, fp: FormationPlan, title: str) -> None:
    """Figures 9 and 11: each vehicle's altitude against its ideal path and the terrain under it."""
    flown = np.concatenate([[fp.initial_positions], fp.positions])
    level = fp.params.fm2.flight_level
    tracks = {f"{name} (planned)": _enu(fp, flown[:, i]) for i, name in enumerate(fp.vehicle_names)}
    plot_profile(file, fp.grid, tracks, title, level.level_cells if level else None, level.band_cells if level else 1,
                 references=[_enu(fp, ideal) for ideal in ideal_tracks(fp)])


def plot_metrics(file: FsPath, fp: FormationPlan, title: str) -> None:
    """Per-cycle formation error, least separation, least clearance and heights above ground."""
    t = np.array([c.t_s for c in fp.cycles])
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    axes[0].plot(t, [c.formation_error_cells for c in fp.cycles], label="formation error (mean, cells)")
    axes[0].plot(t, [c.min_separation_cells for c in fp.cycles], label="least separation (cells)")
    axes[0].axhline(fp.params.safe_distance_cells, color="r", ls=":", label="safe distance")
    axes[1].plot(t, [c.min_clearance_cells for c in fp.cycles], label="least terrain clearance (cells)")
    hag = np.array([c.height_above_ground_cells for c in fp.cycles])
    for i, n in enumerate(fp.vehicle_names):
        axes[2].plot(t, hag[:, i], label=n)
    axes[2].set_ylabel("above ground (cells)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    fig.tight_layout()
    save_png(fig, file, 100)
    plt.close(fig)


def write_trajectories(out: FsPath, fp: FormationPlan) -> FsPath:
    """``trajectories.csv``: vehicle, t_s, ENU x, y, z (m), velocity (m/s)."""
    f = out / "trajectories.csv"
    rows = ["vehicle,t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps"]
    for name, tr in zip(fp.vehicle_names, fp.trajectories):
        for t, p, v in zip(tr.t_s, tr.position_enu_m, tr.velocity_enu_mps):
            rows.append(f"{name},{t:.2f},{p[0]:.3f},{p[1]:.3f},{p[2]:.3f},{v[0]:.3f},{v[1]:.3f},{v[2]:.3f}")
    return write_text(f, "\n".join(rows) + "\n")


def level_shares(fp: FormationPlan) -> dict[str, dict]:
    """Each vehicle's share of cycle positions within +-1 cell of the flight level over the whole route
    (``whole``), and between the start and goal transitions (``judged``, as :func:`planner.metrics.level_stats`
    leaves them out: ``judged_points`` of ``points``, ``start_cells`` and ``goal_cells`` of track each);
    empty without a flight level."""
    level = fp.params.fm2.flight_level
    if level is None:
        return {}
    pos = np.concatenate([[fp.initial_positions], fp.positions])
    out = {}
    for i, name in enumerate(fp.vehicle_names):
        st = level_stats(fp.grid, pos[:, i], level.level_cells)
        out[name] = {"whole": st.share_within_1_whole, "judged": st.share_within_1, "points": len(pos),
                     "judged_points": st.judged_points, "start_cells": st.excluded_start_cells,
                     "goal_cells": st.excluded_goal_cells}
    return out


def level_lines(shares: dict[str, dict], what: str) -> list[str]:
    """The report's lines for :func:`level_shares` of a plan (``what``: which plan)."""
    if not shares:
        return []
    whole = ", ".join(f"{k} {v['whole']:.0%}" for k, v in shares.items())
    judged = ", ".join(f"{k} {v['judged']:.0%} ({v['judged_points']} of {v['points']}, transitions "
                       f"{v['start_cells']:.1f} / {v['goal_cells']:.1f} cells)" for k, v in shares.items())
    return [f"{what}: within +-1 cell of the flight level over the whole route (cycle positions): {whole}",
            f"{what}: the same between the start and goal transitions: {judged}"]


def reproduce(case: str, out: FsPath, progress=None, table_cycles: int = 3, timed_cycles: int = 20) -> CaseReport:
    """Run a case with both engines, write the figures, the table and the metrics; report lines."""
    out = FsPath(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or logger.info
    say(f"{case}: fast engine, 2 followers")
    t0 = time.perf_counter()
    fast = run_case(case)
    fast_s = time.perf_counter() - t0
    say(f"{case}: faithful engine, 2 followers (whole-map FMMs, as the paper; Case 2 holding its level: about 4 minutes)")
    faithful = run_case(case, engine=Engine.FAITHFUL)
    worst, at = engines_worst_difference_cells(fast, faithful)
    constant = None
    if case == "case2":  # the paper's constant speed, against ours slowed while a vehicle is off its level
        say(f"{case}: fast engine at the paper's constant speed")
        sc = paper_scenario()
        constant = plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, case_params(case, hold_level=False))
    per_cycle, refusals = {}, []
    for nf in (2, 3, 4):
        say(f"{case}: timing cycles with {nf} followers")
        if nf == 2:
            f_s, s_s = fast.per_cycle_seconds, faithful.per_cycle_seconds
        else:
            f_s, why = time_cycles(case, nf, Engine.FAST, timed_cycles)
            s_s, _ = time_cycles(case, nf, Engine.FAITHFUL, table_cycles)
            if why:
                refusals.append(f"{nf} followers: the planner refuses this plan ({why}); timed with the check off")
        per_cycle[nf] = {"fast_s": f_s, "faithful_s": s_s, "paper_s": PAPER_PER_CYCLE_S[nf]}
    name = "Case 1 (no flight level)" if case == "case1" else f"Case 2 (flight level {PAPER_FLIGHT_LEVEL_CELLS})"
    n = len(fast.cycles)
    frames = sorted(set(int(round(x)) for x in np.linspace(0, n - 1, 6)))
    say(f"{case}: figures")
    plot_frames(out / "frames_terrain.png", fast, frames, f"{name}: vehicles (red) and partial goals (green)")
    w_of = 0 if case == "case1" else 1
    plot_frames(out / "frames_w.png", fast, frames, f"{name}: W from {fast.vehicle_names[w_of]}'s view", w_of=w_of)
    plot_altitudes(out / "altitude.png", fast, f"{name}: altitude against the ideal path and the terrain")
    plot_metrics(out / "metrics.png", fast, f"{name}: per-cycle metrics")
    write_trajectories(out, fast)
    table = [f"(3 and 4 followers: fast timed over {timed_cycles} cycles, faithful over {table_cycles})",
             "| followers | fast per cycle (s) | faithful per cycle (s) | paper per cycle (s) | paper / fast |",
             "|---|---|---|---|---|"]
    for nf, row in per_cycle.items():
        table.append(f"| {nf} | {row['fast_s']:.4f} | {row['faithful_s']:.3f} | {row['paper_s']:.2f} | "
                     f"{row['paper_s'] / row['fast_s']:.0f}x |")
    totals = (f"whole {case}: fast {fast.total_seconds:.2f} s of planning ({fast_s:.2f} s wall), faithful "
              f"{faithful.total_seconds:.1f} s; paper {PAPER_TOTAL_S[case]} s")
    agree = f"fast vs faithful: worst difference {worst:.2e} cells (cycle {at} of {n}); tolerance 1 cell"
    write_text(out / "table.md", "\n".join([f"# {name}", "", *table, "", *refusals, "", totals, "", agree, ""]))
    metrics = {
        "case": case, "cycles": n, "cycle_s": fast.params.cycle_s,
        "flight_time_s": fast.cycles[-1].t_s,
        "fast_total_s": fast.total_seconds, "faithful_total_s": faithful.total_seconds,
        "paper_total_s": PAPER_TOTAL_S[case],
        "worst_engine_difference_cells": worst, "per_cycle": per_cycle,
        "min_separation_cells": min(c.min_separation_cells for c in fast.cycles),
        "min_height_above_ground_cells": float(min(c.height_above_ground_cells.min() for c in fast.cycles)),
        "max_formation_error_cells": max(c.formation_error_cells for c in fast.cycles),
        "mean_formation_error_cells": float(np.mean([c.formation_error_cells for c in fast.cycles])),
        "within_level_share": level_shares(fast),
        "clock_fitting_slowdown": fast.slowdown,
    }
    if constant is not None:
        metrics["constant_speed"] = {"cycles": len(constant.cycles), "flight_time_s": constant.cycles[-1].t_s,
                                     "clock_fitting_slowdown": constant.slowdown,
                                     "within_level_share": level_shares(constant)}
    write_text(out / "metrics.json", json.dumps(metrics, indent=2))
    lines = [f"{name}: {n} cycles of {fast.params.cycle_s:g} s, flight {fast.cycles[-1].t_s:.0f} s", *table, *refusals, totals,
             agree, f"least separation {metrics['min_separation_cells']:.2f} cells, least height above ground "
             f"{metrics['min_height_above_ground_cells']:.2f} cells, formation error mean "
             f"{metrics['mean_formation_error_cells']:.2f} / max {metrics['max_formation_error_cells']:.2f} cells"]
    lines.append(f"clock fitting (the trajectories kept within the vehicles' limits) slows it {fast.slowdown:.2f}x")
    lines += level_lines(metrics["within_level_share"], "holding the level" if constant is not None else name)
    if constant is not None:
        c = metrics["constant_speed"]
        lines.append(f"at the paper's constant speed: {c['cycles']} cycles, flight {c['flight_time_s']:.0f} s (holding "
                     f"the level takes {metrics['flight_time_s'] / c['flight_time_s']:.1f}x as long), clock fitting "
                     f"{constant.slowdown:.2f}x")
        lines += level_lines(c["within_level_share"], "constant speed")
    return CaseReport(case, n, fast.total_seconds, faithful.total_seconds, worst, per_cycle, lines)
