"""The replans of a flight in its report: drawn on the track figure (the old plan's rest, the new plan,
each zone from the moment it appeared) and listed in ``replans.json``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gcs.files.atomic import write_text
from gcs.flight.log import FlightLog


def draw_replans(ax, log: FlightLog) -> None:
    """On a top view (ENU metres): per replan, the rest of the old plan (grey, dotted), the new one (dashed,
    coloured), where it switched (a cross), and the zone that caused it, labelled with when it appeared."""
    for k, rec in enumerate(log.replans):
        colour = f"C{(k + 3) % 10}"
        for tr in rec.before_enu_m:
            ax.plot(tr[:, 0], tr[:, 1], ":", color="0.5", lw=1)
        for tr in rec.after_enu_m:
            ax.plot(tr[:, 0], tr[:, 1], "--", color=colour, lw=1.2)
        first = rec.after_enu_m[:, 0]
        ax.plot(first[:, 0], first[:, 1], "x", color=colour, ms=8,
                label=f"replan {k + 1} at {rec.t_s:.0f} s: {rec.cause} ({rec.latency_s:.2f} s)")
        if rec.zone_outline_enu_m is not None:
            o = np.asarray(rec.zone_outline_enu_m)
            ax.fill(o[:, 0], o[:, 1], color="red", alpha=0.35, label=f"zone from {rec.t_s:.0f} s")
    if log.replans:
        ax.plot([], [], ":", color="0.5", label="old plan after a replan")


def replan_lines(log: FlightLog) -> list[str]:
    """One summary line per replan."""
    return [rec.line() for rec in log.replans]


def write_replans(out: Path, log: FlightLog) -> Path | None:
    """``replans.json``: each replan's time, cause, latency and compute time, whether it held first, and
    the vehicles that flew on (None written when there was none)."""
    if not log.replans:
        return None
    doc = [{"t_s": round(r.t_s, 2), "cause": r.cause, "latency_s": round(r.latency_s, 3),
            "compute_s": round(r.compute_s, 3), "held": r.held, "vehicles": r.active} for r in log.replans]
    write_text(out / "replans.json", json.dumps(doc, indent=2))
    return out / "replans.json"
