"""The vehicles' own limits, read from each before a flight (PX4's parameters), and the formation's:
the tightest of every vehicle's and the planner's, so that the trajectories sent keep all of them."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from gcs.flight.errors import PreflightRefused
from gcs.vehicles.link import VehicleLink
from gcs.vehicles.params import read_params
from planner.formation_model import VehicleLimits

#: PX4 parameter -> the VehicleLimits field it bounds.
LIMIT_PARAMS = {
    "MPC_XY_VEL_MAX": "max_speed_mps",
    "MPC_ACC_HOR": "max_accel_mps2",
    "MPC_Z_VEL_MAX_UP": "max_climb_mps",
    "MPC_Z_VEL_MAX_DN": "max_descent_mps",
    "MPC_ACC_UP_MAX": "max_accel_up_mps2",
    "MPC_ACC_DOWN_MAX": "max_accel_down_mps2",
}
#: Read too: the offboard loss time. NAV_ACC_RAD is the vehicle's own (our waypoints carry an acceptance
#: radius of 0, which PX4 reads as "use NAV_ACC_RAD"); MIS_DIST_1WP is read before every mission upload
#: (:func:`gcs.vehicles.mission.check_first_waypoint`).
OTHER_PARAMS = ("COM_OF_LOSS_T",)
#: Read where present: what PX4 does when the offboard stream stops.
OFFBOARD_LOSS_ACTION = "COM_OBL_RC_ACT"


@dataclass(frozen=True)
class VehicleParams:
    """What one vehicle says of itself: its limits, its offboard loss time (COM_OF_LOSS_T) and what it
    then does (COM_OBL_RC_ACT; None where it has no such parameter)."""

    system_id: int
    limits: VehicleLimits
    offboard_loss_s: float
    offboard_loss_action: int | None = None


def _checked(system_id: int, name: str, value) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):  # PX4 stores any value it is sent: never divide by one unchecked
        raise PreflightRefused(f"vehicle {system_id}: parameter {name} = {value} is not a positive number")
    return v


async def read_vehicle_params(link: VehicleLink) -> VehicleParams:
    """Read a vehicle's limits; PreflightRefused naming the vehicle and the parameter when one is missing
    (not a PX4 multicopter) or not a positive number."""
    values = await read_params(link, [*LIMIT_PARAMS, *OTHER_PARAMS, OFFBOARD_LOSS_ACTION])
    missing = [n for n in (*LIMIT_PARAMS, *OTHER_PARAMS) if n not in values]
    if missing:
        raise PreflightRefused(f"vehicle {link.system_id}: no answer for parameter(s) {', '.join(missing)} "
                               f"(a PX4 multicopter has them)")
    limits = VehicleLimits(**{field: _checked(link.system_id, name, values[name]) for name, field in LIMIT_PARAMS.items()})
    action = values.get(OFFBOARD_LOSS_ACTION)
    return VehicleParams(link.system_id, limits, _checked(link.system_id, "COM_OF_LOSS_T", values["COM_OF_LOSS_T"]),
                         int(action) if action is not None and math.isfinite(float(action)) else None)


#: Share of a vehicle's own limit the trajectories may use: a controller at its limit cannot make up a lag.
HEADROOM = 0.9


def formation_limits(planned: VehicleLimits, vehicles: list[VehicleParams]) -> VehicleLimits:
    """The tightest of the planner's limits and :data:`HEADROOM` of every vehicle's, field by field."""
    out = planned
    for v in vehicles:
        out = replace(out, **{f.name: min(getattr(out, f.name), HEADROOM * getattr(v.limits, f.name))
                              for f in fields(out)})
    return out
