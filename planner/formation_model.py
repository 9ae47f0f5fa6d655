"""The data of a formation plan: its settings, each cycle, the result, and its error type (pure)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from planner.errors import PlanningError
from planner.fm2 import FM2Params
from planner.grid import Grid
from planner.shapes import Shape
from planner.trajectory import Trajectory

class Engine(Enum):
    """How each cycle's maps are computed."""

    FAITHFUL = "faithful"
    FAST = "fast"


@dataclass(frozen=True)
class VehicleLimits:
    """Kinematic limits of the formation's vehicles (the leader keeps ``leader_speed_mps``)."""

    max_speed_mps: float = 8.0
    max_accel_mps2: float = 1.5
    max_climb_mps: float = 3.0      # PX4's MPC_Z_VEL_MAX_UP
    max_descent_mps: float = 1.5    # PX4's MPC_Z_VEL_MAX_DN
    max_accel_up_mps2: float = 3.0    # within PX4's MPC_ACC_UP_MAX (4)
    max_accel_down_mps2: float = 3.0  # PX4's MPC_ACC_DOWN_MAX

    def describe(self) -> str:
        """The limits in words and units, for a person."""
        return (f"{self.max_speed_mps:g} m/s across, {self.max_accel_mps2:g} m/s² acceleration, climb "
                f"{self.max_climb_mps:g} m/s, descent {self.max_descent_mps:g} m/s")

    def validate(self) -> None:
        """PlanningError naming the first limit that is not a positive finite number (PX4 takes any value
        a parameter is set to, so a limit read from a vehicle is checked here)."""
        for name, value in vars(self).items():
            if not (np.isfinite(value) and value > 0):
                raise PlanningError(f"vehicle limit {name} must be a positive number, got {value}")


@dataclass(frozen=True)
class FormationParams:
    """A formation plan's settings.

    Attributes:
        shape: the followers' offsets (and whether the leader is a vehicle).
        fm2: the FM² settings for the leader's route and every ``W_i`` (flight level included).
        leader_speed_mps: speed of the leader's partial goal along its route.
        cycle_s: time between cycles (the leader's goal moves ``leader_speed * cycle_s`` a cycle).
        limits: vehicle limits bounding each advance.
        safe_distance_cells: least distance allowed between any two vehicles.
        min_clearance_cells: least height above the terrain top allowed (cells).
        engine: faithful or fast.
        window_margin_cells: the fast engine's margin around a vehicle and its partial goal.
        max_cycles: bound of the loop (an error when the route is not finished by then).
        level_slowdown_gain: with a flight level, how strongly the leader's goal slows when a vehicle is
            off its level by more than a cell or short of its partial goal's height (its climb and descent
            limits hold it back): the next cycle's route step is ``1 / (1 + gain * excess_cells)`` of the
            full one, at least ``min_step_fraction``. 0 (the default) keeps the paper's constant speed;
            :data:`planner.scenarios.LEVEL_SLOWDOWN_GAIN` (16) holds every vehicle of Case 2 within +-1 cell
            of the level for >= 90 % of the route (measured on the cycle positions: leader 100 %, followers
            91 % and 91 %), and the flight takes 4.3x as long: PX4's 1.5 m/s descent cannot follow the
            terrain's drops at the leader's 5 m/s.
        min_step_fraction: the least share of the route step a cycle keeps when slowed.
    """

    shape: Shape
    fm2: FM2Params = FM2Params()
    leader_speed_mps: float = 5.0
    cycle_s: float = 4.0
    limits: VehicleLimits = VehicleLimits()
    safe_distance_cells: float = 2.0
    min_clearance_cells: float = 1.0
    engine: Engine = Engine.FAST
    window_margin_cells: int = 6
    max_cycles: int = 2000
    level_slowdown_gain: float = 0.0
    min_step_fraction: float = 0.05

    def validate(self) -> None:
        """PlanningError naming the first bad setting."""
        if not self.leader_speed_mps > 0:
            raise PlanningError(f"leader speed must be > 0 m/s, got {self.leader_speed_mps}")
        if not self.cycle_s > 0:
            raise PlanningError(f"cycle time must be > 0 s, got {self.cycle_s}")
        lim = self.limits
        lim.validate()
        if lim.max_speed_mps < self.leader_speed_mps:
            raise PlanningError(f"vehicles ({lim.max_speed_mps} m/s) cannot keep up with the leader's "
                                f"{self.leader_speed_mps} m/s")
        if self.fm2.saturation_m is None:
            raise PlanningError("formation planning needs a saturation distance (W must be local)")
        self.fm2.validate()


@dataclass(frozen=True)
class FormationNow:
    """A formation in flight, to plan on from: ``positions_ijk (n_vehicles, 3)`` index space (float) and
    ``velocities_enu_mps (n_vehicles, 3)`` east, north, up, in the plan's vehicle order."""

    positions_ijk: np.ndarray
    velocities_enu_mps: np.ndarray


@dataclass(frozen=True)
class CycleRecord:
    """One cycle: positions ``(n_vehicles, 3)`` (index space, float), partial goals, ``B`` per
    follower, the formation's heading ``v`` (unit x-y), metrics."""

    t_s: float
    positions: np.ndarray
    partial_goals: np.ndarray
    b: np.ndarray
    heading_xy: np.ndarray
    formation_error_cells: float
    min_separation_cells: float
    min_clearance_cells: float
    height_above_ground_cells: np.ndarray
    seconds: float


@dataclass(frozen=True)
class FormationPlan:
    """The result: the leader's route, every cycle, and time-stamped trajectories per vehicle.

    ``vehicle_names[k]`` says which vehicle row ``k`` of the arrays is ("leader", "follower 1", ...).
    """

    grid: Grid
    params: FormationParams
    leader_route: np.ndarray
    initial_positions: np.ndarray
    cycles: list[CycleRecord]
    vehicle_names: list[str]
    trajectories: list[Trajectory] = field(default_factory=list)
    route_seconds: float = 0.0
    slowdown: float = 1.0  # trajectories' duration over the cycles' (time warped to keep the limits)

    @property
    def positions(self) -> np.ndarray:
        """``(n_cycles, n_vehicles, 3)`` index-space positions."""
        return np.stack([c.positions for c in self.cycles])

    @property
    def per_cycle_seconds(self) -> float:
        """Mean computing time of a cycle (the first one excluded when there are more)."""
        s = [c.seconds for c in self.cycles[1:]] or [c.seconds for c in self.cycles]
        return float(np.mean(s))

    @property
    def total_seconds(self) -> float:
        """Route plus every cycle's computing time."""
        return self.route_seconds + sum(c.seconds for c in self.cycles)


#: Cycles the formation may take to settle at the goal after the leader's route has ended.
SETTLE_CYCLES = 60


class FormationError(PlanningError):
    """The formation cannot be planned safely; the message says when, where and which vehicles."""
