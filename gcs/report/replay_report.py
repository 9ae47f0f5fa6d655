"""``fm2gcs replay``: a summary of a telemetry log and PNG plots (track, altitude, mode timeline)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs.files.errors import FileFormatError

from gcs.protocol.px4 import MAVLINK as M
from gcs.report.figures import plt, save_png
from gcs.vehicles.telemetry import FleetTelemetry
from gcs.vehicles.tlog import read_tlog


def replay_with_tracks(path: Path):
    """Fleet state plus per-vehicle samples ``{sysid: float (N, 4)}`` of (t, lat, lon, alt_rel_m)."""
    fleet = FleetTelemetry()
    tracks: dict[int, list] = {}
    packets = 0
    for t, msg in read_tlog(path):
        packets += 1
        v = fleet.update(msg, t)
        if v is not None and msg.get_type() == "GLOBAL_POSITION_INT" and v.position_t_s == t:  # accepted
            tracks.setdefault(v.system_id, []).append((t, msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000))
    return fleet, {k: np.array(v) for k, v in tracks.items()}, packets


def armed_time_s(v) -> float:
    """Seconds armed, from the heartbeats: each armed stretch between changes, the last one up to the
    last heartbeat (a log armed throughout has one change and is armed all along)."""
    ends = [c.t_s for c in v.mode_changes[1:]] + [v.heartbeat_t_s or 0.0]
    return sum(max(0.0, end - c.t_s) for c, end in zip(v.mode_changes, ends) if c.armed)


def end_state(v) -> str:
    """How the log leaves the vehicle: armed or not by its last heartbeat, and where by its last
    EXTENDED_SYS_STATE (``disarmed, on the ground``; ``ARMED, in the air``; no landed state: just the first)."""
    from gcs.protocol.px4 import LandedState

    armed = "ARMED" if v.armed else "disarmed"
    where = {LandedState.ON_GROUND: "on the ground", LandedState.IN_AIR: "in the air", LandedState.TAKEOFF:
             "taking off", LandedState.LANDING: "landing"}.get(v.landed_state)
    return f"{armed}, {where}" if where else armed


def _enum_name(enum: str, value) -> str:
    entry = M.enums[enum].get(value) if value is not None else None
    return entry.name.removeprefix(enum + "_").lower() if entry is not None else f"{enum.lower()} {value}"


def vehicle_kind(v) -> str:
    """The vehicle's type and autopilot as its heartbeats say (``quadrotor, ardupilotmega``)."""
    return f"{_enum_name('MAV_TYPE', v.vehicle_type)}, {_enum_name('MAV_AUTOPILOT', v.autopilot)}"


def write_replay_report(path: Path, out_dir: Path) -> list[str]:
    """Write ``track.png``, ``altitude.png``, ``modes.png``; return the summary lines."""
    fleet, tracks, packets = replay_with_tracks(path)
    if not fleet.vehicles:  # text, junk, a .plan: refused before anything is written
        raise FileFormatError(f"{path}: no vehicle in its {packets} packets ({fleet.bad_frames} corrupt "
                              f"frames): not a MAVLink telemetry log")
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [f"{path.name}: {packets} packets, {fleet.bad_frames} corrupt frames skipped, {len(fleet.vehicles)} vehicle(s)"]
    t0 = min((tr[0, 0] for tr in tracks.values() if len(tr)), default=0.0)
    fig1, ax1 = plt.subplots(figsize=(7, 6))
    fig2, ax2 = plt.subplots(figsize=(10, 4))
    fig3, ax3 = plt.subplots(figsize=(10, 1 + 0.6 * max(1, len(fleet.vehicles))))
    for row, (sysid, v) in enumerate(sorted(fleet.vehicles.items())):
        tr = tracks.get(sysid)
        names = [c.name for c in v.mode_changes]
        seq = [n for i, n in enumerate(names) if i == 0 or n != names[i - 1]]
        lines.append(f"  system {sysid}: {vehicle_kind(v)}, armed {armed_time_s(v):.0f} s, modes {' > '.join(seq)}, "
                     f"ends {end_state(v)}")
        if tr is not None and len(tr):
            lines.append(f"    last position {tr[-1, 1]:.6f}, {tr[-1, 2]:.6f}; highest {tr[:, 3].max():.1f} m above home")
            lat0 = tr[0, 1]
            x = (tr[:, 2] - tr[0, 2]) * 111_320 * np.cos(np.radians(lat0))
            y = (tr[:, 1] - tr[0, 1]) * 111_320
            ax1.plot(x, y, label=f"system {sysid}")
            ax2.plot(tr[:, 0] - t0, tr[:, 3], label=f"system {sysid}")
        for a, b in zip(v.mode_changes, v.mode_changes[1:] + [None]):
            end = b.t_s if b is not None else (tr[-1, 0] if tr is not None and len(tr) else a.t_s)
            ax3.barh(row, end - a.t_s, left=a.t_s - t0, color="tab:red" if a.armed else "tab:gray", alpha=0.6)
            ax3.text(a.t_s - t0, row, a.name[:8], fontsize=6, va="center")
    ax1.set(xlabel="east of first fix (m)", ylabel="north of first fix (m)", title="track")
    ax1.axis("equal")
    if tracks:
        ax1.legend()
    ax2.set(xlabel="time (s)", ylabel="altitude above home (m)", title="altitude")
    if tracks:
        ax2.legend()
    ax3.set(xlabel="time (s)", title="modes (red: armed)")
    ax3.set_yticks(range(len(fleet.vehicles)), [f"sys {s}" for s in sorted(fleet.vehicles)])
    down = sum(end_state(v) == "disarmed, on the ground" for v in fleet.vehicles.values())
    lines.append(f"{down} of {len(fleet.vehicles)} vehicle(s) end disarmed on the ground (their last heartbeat and "
                 f"landed state)")
    for name, fig in (("track.png", fig1), ("altitude.png", fig2), ("modes.png", fig3)):
        fig.tight_layout()
        save_png(fig, out_dir / name, 100)
        plt.close(fig)
    return lines
