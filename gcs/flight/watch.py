"""The safety watch: links, modes, separation and tracking, checked on every sample of a flight."""

from __future__ import annotations

import numpy as np

from gcs.flight.events import LostPolicy
from gcs.flight.options import FlightOptions
from gcs.protocol.geo import EnuFrame, NedFrame, ned_to_enu
from gcs.protocol.px4 import FlightMode
from gcs.vehicles.link import VehicleLink
from gcs.flight.spread import NEAR_GROUND_M
from planner.metrics import closest_pair

def _enu_of(link: VehicleLink, grid_frame: EnuFrame, frame: NedFrame) -> np.ndarray | None:
    """The vehicle's last local position in the grid's ENU frame (``frame``: the vehicle's own)."""
    if link.telemetry.local_ned_m is None:
        return None
    return ned_to_enu(grid_frame, frame, np.asarray(link.telemetry.local_ned_m))


def flown_enu(links, frames, grid_frame: EnuFrame) -> np.ndarray | None:
    """``(n_vehicles, 3)`` grid-ENU positions of every vehicle; None until each has reported one."""
    flown = [_enu_of(l, grid_frame, fr) for l, fr in zip(links, frames)]
    return None if any(f is None for f in flown) else np.array(flown)


def flown_velocity_enu(links) -> np.ndarray:
    """``(n_vehicles, 3)`` ENU velocities (m/s) from each vehicle's LOCAL_POSITION_NED, zero until it has
    sent one (the vehicles' local frames are a few kilometres apart at most: their axes agree to 1e-3)."""
    out = np.zeros((len(links), 3))
    for k, l in enumerate(links):
        v = l.telemetry.local_velocity_ned_mps
        if v is not None:
            out[k] = (v[1], v[0], -v[2])
    return out


def check_sample(links, flown: np.ndarray, planned: np.ndarray, opts: FlightOptions, in_formation: bool,
                 offboard: bool, homes_z_m: np.ndarray, tracking_bound_m: float) -> str | None:
    """Why the flight must stop at this sample (None: it goes on). ``links``: the active vehicles, the
    leader first (a follower's low battery, when re-forming, is the replanner's). ``flown``/``planned``
    ``(n, 3)`` grid ENU; separation is watched in every phase between vehicles both more than NEAR_GROUND_M above
    their homes (``homes_z_m (n,)``), tracking in the formation phase."""
    for i, l in enumerate(links):
        if not l.connected:
            return f"link to vehicle {l.system_id} lost"
        charge = l.telemetry.battery_remaining
        if charge is not None and charge < opts.battery_low and (i == 0 or opts.on_lost is not LostPolicy.REFORM):
            return (f"vehicle {l.system_id} battery at {charge:.0%} (low: {opts.battery_low:.0%})"
                    + (": it lands where it is" if charge < opts.battery_critical else ""))
        if offboard and l.telemetry.mode is not FlightMode.OFFBOARD and any(
                c.mode is FlightMode.OFFBOARD for c in l.telemetry.mode_changes):
            mode = l.telemetry.mode.name if l.telemetry.mode else "unknown"
            return f"vehicle {l.system_id} left offboard (now {mode})"
    if len(links) > 1:
        d, a, b = closest_pair(flown, flown[:, 2] - homes_z_m > NEAR_GROUND_M)
        if d < opts.safe_distance_m:
            a, b = sorted((a, b))
            return (f"vehicles {links[a].system_id} and {links[b].system_id} only {d:.1f} m apart "
                    f"(safe distance {opts.safe_distance_m:g} m)")
    if in_formation:
        err = np.linalg.norm(flown - planned, axis=1)
        worst = int(np.argmax(err))
        if err[worst] > tracking_bound_m:
            return (f"vehicle {links[worst].system_id} {err[worst]:.1f} m off its trajectory "
                    f"(bound {tracking_bound_m:g} m = {opts.max_tracking_cells:g} cells)")
    return None
