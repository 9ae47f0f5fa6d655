"""What may change while a formation flies, and what a replan leaves in the flight's record.

Events come timed from an events file (``fm2gcs fly --events``), from the service's request topic, or
from the safety watch itself (a vehicle lost). A zone's cells depend on where the plan was placed, so
an event carries functions of the placed grid, given by the layer that read the zone.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from gcs.protocol.geo import EnuFrame
from planner.grid import Grid


class EventKind(Enum):
    """What happened."""

    ZONE = "zone"      # a no-fly zone appeared
    GOAL = "goal"      # a new goal
    LOST = "lost"      # a vehicle left the formation (link lost, left offboard, battery low)


class LostPolicy(Enum):
    """What the formation does when a follower is lost."""

    ABORT = "abort"    # every vehicle holds, then lands or returns (the abort action)
    REFORM = "reform"  # the others re-form, the shape with one vehicle fewer, and fly on to the goal


@dataclass(frozen=True)
class FlightEvent:
    """One event.

    Attributes:
        kind: what happened.
        name: how the record names it (a zone's name, "goal", "vehicle 3").
        at_s: for a timed event, the vehicles' seconds since the formation phase began; None: now.
        goal_ijk: the new goal cell (GOAL).
        zone_cells: ``(grid, frame) -> bool mask`` shaped as the grid: the cells the zone (with its
            clearance) takes, for the plan placed in ``frame`` (ZONE).
        zone_outline: ``(grid, frame) -> (k, 2)`` ENU metres of the zone's outline, for the figures (ZONE).
        vehicle: the plan's index of the vehicle lost (LOST).
        why: what the watch saw (LOST).
    """

    kind: EventKind
    name: str
    at_s: float | None = None
    goal_ijk: tuple[int, int, int] | None = None
    zone_cells: Callable[[Grid, EnuFrame], np.ndarray] | None = None
    zone_outline: Callable[[Grid, EnuFrame], np.ndarray] | None = None
    vehicle: int | None = None
    why: str = ""


class EventInbox:
    """Events for a flight in progress from outside it (the service's requests): put from the event loop,
    taken by the flight at its next step."""

    def __init__(self) -> None:
        self._events: list[FlightEvent] = []

    def put(self, event: FlightEvent) -> None:
        """One event, acted on at the flight's next step."""
        self._events.append(event)

    def take(self) -> list[FlightEvent]:
        """Every event put since the last take."""
        out, self._events = self._events, []
        return out


@dataclass
class ReplanRecord:
    """One replan as flown: when (formation seconds), why, how long from the event to the first new
    setpoint (wall seconds), whether the vehicles held first, and the planned tracks before and after
    (``(n, T, 3)`` grid ENU m, the rest of the old plan from the switch; the new plan)."""

    t_s: float
    cause: str
    latency_s: float
    compute_s: float
    held: bool
    before_enu_m: np.ndarray
    after_enu_m: np.ndarray
    zone_outline_enu_m: np.ndarray | None = None
    active: list[int] = field(default_factory=list)

    def line(self) -> str:
        """One line for the summary."""
        hold = ", held first" if self.held else ""
        return (f"replan at {self.t_s:.0f} s ({self.cause}): first new setpoint {self.latency_s:.2f} s after the "
                f"event (planned in {self.compute_s:.2f} s){hold}; vehicles {self.active}")
