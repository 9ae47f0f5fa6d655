"""How a formation is flown: the mode that carries the trajectories, the bounds, what an abort does."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

class FlyMode(Enum):
    """How the trajectories reach the vehicles."""

    OFFBOARD = "offboard"   # streamed setpoints, in step
    MISSION = "mission"     # each vehicle's waypoints uploaded, all started together


class AbortAction(Enum):
    """What the formation does after holding when something goes wrong."""

    LAND = "land"
    RETURN = "return"


@dataclass(frozen=True)
class FlightOptions:
    """How to fly: rates, bounds, the vehicles' time scale (a simulator's speed factor)."""

    mode: FlyMode = FlyMode.OFFBOARD
    rate_hz: float = 20.0
    time_scale: float = 1.0
    safe_distance_m: float = 30.0
    max_tracking_error_m: float = 45.0
    abort_action: AbortAction = AbortAction.LAND
    landing_timeout_s: float = 240.0
