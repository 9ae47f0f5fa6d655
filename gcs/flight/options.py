"""How a formation is flown: the mode that carries the trajectories, the bounds, what an abort does."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from gcs.flight.events import LostPolicy

class FlyMode(Enum):
    """How the trajectories reach the vehicles."""

    OFFBOARD = "offboard"   # streamed setpoints, in step
    MISSION = "mission"     # each vehicle's waypoints uploaded, all started together


class AbortAction(Enum):
    """What the formation does after holding when something goes wrong."""

    LAND = "land"
    RETURN = "return"


#: How long a vehicle that cannot be heard is still commanded down (simulated seconds): PX4's own
#: failsafe return from a few hundred metres takes about this long.
LOST_LINK_WAIT_S = 180.0


@dataclass(frozen=True)
class FlightOptions:
    """How to fly: rates, bounds, the vehicles' time scale (a simulator's speed factor).

    ``safe_distance_m``: least distance between two vehicles both above the take-off zone (the plan's
    safe distance when the job sets it); ``max_tracking_cells``: how far off its trajectory a vehicle may
    be, in cells of the plan's grid (metres = cells * the grid's cell size); ``lost_link_wait_s``: how
    long a vehicle whose link is lost is still commanded down, with back-off, waiting to hear it again;
    ``on_lost``: what a lost follower does to the formation (abort, or re-form without it); ``battery_low``:
    the charge (0-1) below which a vehicle ends the flight (the leader always; a follower, when re-forming,
    is lost to the formation instead and commanded down alone); ``battery_critical``: below it that vehicle
    lands where it is, whatever the abort action (PX4's BAT_LOW_THR and BAT_CRIT_THR defaults).
    """

    mode: FlyMode = FlyMode.OFFBOARD
    rate_hz: float = 20.0
    time_scale: float = 1.0
    safe_distance_m: float = 30.0
    max_tracking_cells: float = 3.0
    abort_action: AbortAction = AbortAction.LAND
    lost_link_wait_s: float = LOST_LINK_WAIT_S
    on_lost: LostPolicy = LostPolicy.ABORT
    battery_low: float = 0.15
    battery_critical: float = 0.07

    def tracking_bound_m(self, cell_m: float) -> float:
        """The tracking bound in metres on a grid of ``cell_m`` cells."""
        return self.max_tracking_cells * cell_m
