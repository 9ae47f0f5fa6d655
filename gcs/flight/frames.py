"""A plan's trajectories in each vehicle's own frame: the planner's ENU grid to the vehicle's local NED
(about its GPS_GLOBAL_ORIGIN, as PX4's LOCAL_POSITION_NED and offboard setpoints are)."""

from __future__ import annotations

from gcs.protocol.geo import EnuFrame, NedFrame, enu_to_ned, enu_velocity_to_ned
from gcs.vehicles.offboard import NedTrajectory
from planner.trajectory import Trajectory


def trajectory_to_vehicle_ned(traj: Trajectory, grid_frame: EnuFrame, vehicle_origin) -> NedTrajectory:
    """Convert a planner trajectory (ENU about ``grid_frame``) into the vehicle's NED frame about
    ``vehicle_origin`` (its HOME_POSITION or GPS_GLOBAL_ORIGIN), vectorised over all samples."""
    frame = vehicle_origin if isinstance(vehicle_origin, NedFrame) else NedFrame(vehicle_origin)
    return NedTrajectory(traj.t_s, enu_to_ned(grid_frame, frame, traj.position_enu_m),
                         enu_velocity_to_ned(traj.velocity_enu_mps))
