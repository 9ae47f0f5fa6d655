"""The one-screen view of a vehicle that ``fm2gcs status`` shows (pure: telemetry in, lines out)."""

from __future__ import annotations

import math

from gcs.protocol.px4 import SystemStatus
from gcs.vehicles.telemetry import VehicleTelemetry


def _age(t: VehicleTelemetry, field_t_s: float | None, now_s: float) -> str:
    a = t.age_s(field_t_s, now_s)
    return "never" if math.isinf(a) else f"{a:4.1f} s ago"


def render_status(t: VehicleTelemetry, now_s: float, connected: bool, where: str) -> list[str]:
    """Lines describing vehicle ``t`` at monotonic time ``now_s``; ages use the same clock."""
    mode = t.mode.name if t.mode is not None else (f"custom {t.custom_mode}" if t.custom_mode is not None else "?")
    try:
        status = SystemStatus(t.system_status).name if t.system_status is not None else "?"
    except ValueError:
        status = str(t.system_status)
    lines = [f"vehicle {t.system_id} on {where}: {'LINK OK' if connected else 'LINK LOST'} "
             f"(heartbeat {_age(t, t.heartbeat_t_s, now_s)})",
             f"  mode {mode:<10} {'ARMED' if t.armed else 'disarmed':<9} status {status:<9} "
             f"landed {t.landed_state.name if t.landed_state is not None else '?'}"]
    if t.position is not None:
        p = t.position
        lines.append(f"  position {p.lat_deg:.7f}, {p.lon_deg:.7f}  alt {p.alt_amsl_m:7.1f} m AMSL, "
                     f"{t.alt_rel_m:6.1f} m above home  ({_age(t, t.position_t_s, now_s)})")
    else:
        lines.append("  position ?")
    if t.velocity_ned_mps is not None:
        vn, ve, vd = t.velocity_ned_mps
        lines.append(f"  velocity N {vn:5.1f}  E {ve:5.1f}  D {vd:5.1f} m/s  ground speed {math.hypot(vn, ve):4.1f} m/s")
    if t.local_ned_m is not None:
        n, e, d = t.local_ned_m
        lines.append(f"  local NED {n:8.1f} {e:8.1f} {d:8.1f} m  ({_age(t, t.local_t_s, now_s)})")
    if t.attitude_rpy_rad is not None:
        r, pch, y = (math.degrees(v) for v in t.attitude_rpy_rad)
        lines.append(f"  attitude roll {r:5.1f}  pitch {pch:5.1f}  yaw {y:6.1f} deg")
    bat = f"{t.battery_remaining * 100:3.0f} %" if t.battery_remaining is not None else "?"
    volt = f"{t.battery_voltage_v:.2f} V" if t.battery_voltage_v is not None else ""
    gps = f"fix {t.gps_fix}, {t.gps_satellites} satellites" if t.gps_fix is not None else "?"
    lines.append(f"  battery {bat} {volt}   GPS {gps}")
    h = t.home
    lines.append(f"  home {h.lat_deg:.7f}, {h.lon_deg:.7f}, {h.alt_amsl_m:.1f} m AMSL" if h else "  home ?")
    for ts, sev, text in t.statustexts[-3:]:
        lines.append(f"  [{sev}] {text}  ({now_s - ts:4.1f} s ago)")
    return lines
