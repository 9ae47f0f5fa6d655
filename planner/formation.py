"""Leader-followers formation planning with FM², as the paper's "UAVs formation algorithm" (pure).

The leader's route is an FM² path. Then a loop of cycles: in each, every vehicle ``i`` gets its own
``W_i`` (terrain plus every other vehicle as an obstacle), a partial goal (the leader's: its route a
cycle ahead; a follower's: the shape's offsets about the leader, the lateral one scaled by
``B = 2 - W_i`` at its own position), ``T_i`` from that goal, a gradient descent from where it is,
and an advance along that partial path bounded by its speed, acceleration and climb limits.

Two engines give the same answer:
- ``faithful`` recomputes the whole-map distance map and FMM per vehicle per cycle, as the paper;
- ``fast`` takes ``min(terrain distance, distance to the other vehicles)`` (the exact distance to
  their union, which is what the faithful map is: the authors' "minimum" trick) and marches only a
  window around the vehicle and its partial goal, widened whenever the window cuts the way off.

Beyond the paper, for dense formations (a block of a hundred): two vehicles whose advances end closer than
the safe distance advance again against where the others end, a vehicle the others' safe distance walls in
holds a cycle (up to ``HELD_CYCLES``), and from ``FREE_B_SETTLE_CYCLES`` into the settling at the goal each
follower's ``B`` stays; a plan that needs none of them is the paper's, to the bit.

Readings (paper-notes "Formation"): every vehicle is one cell; a partial goal inside terrain, on
another vehicle or off the map moves to the nearest free cell; without a flight level followers
fly at the leader's height, with one at the terrain under them plus the level; heights are in
index space (integers = cell centres). With a flight level only the leader's ``W`` gets Algorithm
1's exponents ("the fixed flight level is maintained by the leader ... using p1 and p2 to modify
the map W"); a follower's level is imposed by its partial goals, so its ``W_i`` is the plain one
(with the band in it too, a follower left above the level by a terrain drop steeper than it may
descend turns back to where the band is near, and the formation falls apart).
"""

from __future__ import annotations

import time
from contextlib import ExitStack
from dataclasses import replace

import numpy as np

from planner.cycle_workers import MIN_VEHICLES, CycleWorkers
from planner.eikonal import distance_to_obstacles_m
from planner.fm2 import plan
from planner.formation_model import (SETTLE_CYCLES, CycleRecord, Engine, FormationError, FormationNow,
                                     FormationParams, FormationPlan, VehicleLimits)
from planner.formation_safety import check_fits, check_places_fit, check_separation, cycle_record
from planner.grid import Grid
from planner.metrics import pairs_closer_than, pairwise_distances
from planner.partial_goals import PartialGoals
from planner.partial_paths import CycleMaps, Unreachable, advance_along, clearance_grid, fmt_point, partial_path, w_params
from planner.route_geometry import arc_length, heading_ahead_xy, horizontal_arc_length, point_at, turn_towards
from planner.shapes import Shape
from planner.trajectory import fit_to_limits, trajectories_from_cycles

__all__ = ["CycleRecord", "Engine", "FormationError", "FormationNow", "FormationParams", "FormationPlan", "VehicleLimits",
           "plan_formation", "vehicle_speed_map"]


#: How many times a cycle's advances that end too close are advanced again (:meth:`_CycleLoop._kept_apart`).
APART_ROUNDS = 4
#: Cycles of settling at the goal with each follower's B read afresh; then B stays, so the places stop moving
#: (seen: two followers of a block of 99 swapping places 3 cells apart every cycle, as each one's B followed
#: the other's distance, for the 60 cycles the settling may take).
FREE_B_SETTLE_CYCLES = 10
#: How many cycles on end a vehicle walled in by the others' safe distance holds where it is before the plan
#: is refused.
HELD_CYCLES = 3


def _nearest(points: np.ndarray, me: int, at: np.ndarray) -> float:
    """Distance from ``at`` to the nearest of ``points (n, 3)`` but ``me``."""
    d = np.linalg.norm(np.delete(points, me, axis=0) - at, axis=1)
    return float(d.min()) if len(d) else np.inf


def _names(shape: Shape) -> list[str]:
    names = ["leader"] if shape.has_leader else []
    return names + [f"{'vehicle' if not shape.has_leader else 'follower'} {k + 1}" for k in range(shape.n_followers)]


class _CycleLoop:
    """The paper's loop of cycles over one leader route: per cycle the route goal moves on, the
    heading turns towards the route ahead, every vehicle gets its partial goal and advances along
    its partial path within its limits; each cycle is checked and recorded."""

    def __init__(self, grid: Grid, terrain: Grid, route: np.ndarray, params: FormationParams,
                 start_velocity_mps: np.ndarray | None = None, distance_m: np.ndarray | None = None) -> None:
        self.params, self.route, self.terrain, self.grid = params, route, terrain, grid
        shape = params.shape
        self.maps = CycleMaps(grid, params, terrain, distance_m)
        self.s, self.sh = arc_length(route), horizontal_arc_length(route)
        cell, dt, lim = grid.cell_m, params.cycle_s, params.limits
        self.step_leader = params.leader_speed_mps * dt / cell
        self.max_step = lim.max_speed_mps * dt / cell
        self.max_climb = lim.max_climb_mps * dt / cell
        self.max_descent = lim.max_descent_mps * dt / cell
        self.max_dstep = lim.max_accel_mps2 * dt ** 2 / cell  # change of a cycle's advance
        self.names = _names(shape)
        self.n = shape.n_vehicles
        self.lead = 0 if shape.has_leader else None
        self.fol = np.arange(1, self.n) if shape.has_leader else np.arange(self.n)
        self.keep_radius = params.safe_distance_cells + 1.0  # goals and paths stay this far from the others
        self.goals = PartialGoals(self.maps, params, terrain, self.fol, self.keep_radius)
        # The heading v: toward the route a formation-size ahead (the formation cannot follow bends
        # smaller than itself), turned no faster than the farthest follower can swing round with the
        # speed it has beyond the leader's.
        self.ahead = max(4.0, shape.width_cells())
        reach = float(np.max(np.linalg.norm(shape.offsets_cells[:, :2], axis=1))) if shape.n_followers else 0.0
        spare = self.max_step - self.step_leader
        self.max_turn = spare / reach if reach > 0 and spare > 0 else np.pi
        self.at = 0.0
        first = heading_ahead_xy(route, self.s, self.sh, self.at, self.ahead)
        self.heading = first if first is not None else np.array([1.0, 0.0])
        self.last_step = np.zeros(self.n)
        if start_velocity_mps is not None:  # a formation already flying: its speeds, and the leader's heading
            v = np.asarray(start_velocity_mps, dtype=float)
            self.last_step = np.minimum(np.linalg.norm(v, axis=1) * dt / cell, self.max_step)
            lv = v[self.lead, :2] if self.lead is not None else v[:, :2].mean(axis=0)
            if np.linalg.norm(lv) > 0.5:
                self.heading = lv / np.linalg.norm(lv)
        self.settling = 0  # cycles begun since the leader's route goal reached the route's end
        self.settle_b: np.ndarray | None = None  # B held from FREE_B_SETTLE_CYCLES into the settling on
        self.blocked_since: dict[int, int] = {}  # vehicle -> the first cycle of the cycles it has held, walled in
        self.step_fraction = 1.0  # of the route step this cycle; below 1 when vehicles lag their level
        self.workers: CycleWorkers | None = None  # processes advancing the vehicles side by side, when given

    def initial_positions(self) -> np.ndarray:
        """Leader at its start, followers at their nominal places (snapped to free cells), checked."""
        positions = np.zeros((self.n, 3))
        leader_pos = self.route[0].copy()
        if self.lead is not None:
            positions[self.lead] = leader_pos
        taken = [np.rint(leader_pos).astype(int)] if self.lead is not None else []
        positions[self.fol] = self.goals.for_followers(leader_pos, self.heading, np.ones(len(self.fol)), taken,
                                                       np.zeros((0, 3), int))
        check_separation(positions, self.names, 0, 0.0, self.params.safe_distance_cells)
        return positions

    def _b(self, cells: np.ndarray) -> np.ndarray:
        """B at each follower's own position, from its W_i (terrain and the other vehicles)."""
        near = pairwise_distances(cells)
        np.fill_diagonal(near, np.inf)
        fm2 = self.params.fm2
        d = np.minimum(self.maps.terrain_d_m[tuple(cells[self.fol].T)], near[self.fol].min(axis=1) * self.grid.cell_m)
        return 2.0 - np.minimum(d, fm2.saturation_m) / fm2.saturation_m

    def cycle(self, c: int, positions: np.ndarray) -> CycleRecord:
        """Cycle ``c`` (from 1) from ``positions``: its record, with the new positions."""
        tc = time.perf_counter()
        self.at = min(self.at + self.step_leader * self.step_fraction, self.s[-1])
        route_goal = point_at(self.route, self.s, self.at)
        self.heading = turn_towards(self.heading, heading_ahead_xy(self.route, self.s, self.sh, self.at, self.ahead),
                                    self.max_turn)
        cells = np.rint(positions).astype(int)
        b = self._b(cells)
        if self.route_done:
            self.settling += 1
            if self.settling > FREE_B_SETTLE_CYCLES:  # the places stop moving: a crowd cannot chase its own B round
                b = self.settle_b = self.settle_b if self.settle_b is not None else b
        lead, fol = self.lead, self.fol
        taken = [cells[lead]] if lead is not None else []
        goals = np.zeros((self.n, 3))
        if lead is not None:
            goals[lead] = self.maps.nearest_free(route_goal, np.zeros((0, 3), int), cells[fol], self.keep_radius)
        # a swarm's virtual leader is its route goal
        goals[fol] = self.goals.for_followers(route_goal if lead is None else positions[lead], self.heading, b, taken,
                                              cells)
        steps = self.last_step.copy()
        if self.workers is not None:
            new = self.workers.advance_all(c, cells, positions, goals)
        else:
            new = np.array([self.advance(c, i, cells, positions[i], goals[i]) for i in range(self.n)])
        new = self._kept_apart(c, cells, positions, goals, new, steps)
        rec = cycle_record(self.maps, self.params, c, new, goals, b, route_goal, self.heading, fol, lead,
                           time.perf_counter() - tc, self.names)
        self._slow_for_level(rec)
        return rec

    def _kept_apart(self, c: int, cells: np.ndarray, positions: np.ndarray, goals: np.ndarray, new: np.ndarray,
                    steps: np.ndarray) -> np.ndarray:
        """The cycle's advances ``new``, with any two that end closer than the safe distance advanced again.

        Every vehicle avoids where the others *are* (the paper's ``W_i``), not where they go: in a dense
        formation (a block of a hundred) two neighbours may step towards one spot. Each pair that does, the
        later vehicle advances again from where it is, avoiding where every other vehicle now ends
        (``steps``: the advances' limits the cycle started with), up to ``APART_ROUNDS`` times; a plan whose
        vehicles stay apart without it is unchanged, to the bit."""
        safe = self.params.safe_distance_cells
        for r in range(APART_ROUNDS):
            close = pairs_closer_than(new, safe)
            if not close:
                break
            ends = np.rint(new).astype(int)
            # the later of each pair first; if that did not part them, the earlier
            for j in sorted({pair[1 - r % 2] for pair in close}):
                others = ends.copy()
                others[j] = cells[j]
                self.last_step[j] = steps[j]
                moved = self.advance(c, j, others, positions[j], goals[j])
                if _nearest(new, j, moved) < safe <= _nearest(new, j, positions[j]):
                    moved = positions[j].copy()  # its climb limit kept it beside another (the path went under): it holds
                    self.last_step[j] = 0.0
                new[j] = moved
                ends[j] = np.rint(new[j]).astype(int)
        return new

    def _slow_for_level(self, rec: CycleRecord) -> None:
        """The next cycle's share of the route step: slowed while a vehicle is more than a cell off its
        flight level or short of its partial goal's height (PX4's climb and descent limits hold it)."""
        p, level = self.params, self.params.fm2.flight_level
        if level is None or p.level_slowdown_gain <= 0:
            return
        lag = np.maximum(np.abs(rec.partial_goals[:, 2] - rec.positions[:, 2]),
                         np.abs(rec.height_above_ground_cells - level.level_cells))
        excess = max(0.0, float(lag.max()) - 0.5)
        self.step_fraction = float(np.clip(1.0 / (1.0 + p.level_slowdown_gain * excess), p.min_step_fraction, 1.0))

    def advance(self, c: int, i: int, cells: np.ndarray, here: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Vehicle ``i``'s new position in cycle ``c``: from ``here`` along its partial path to ``goal``, with
        the others at ``cells (n, 3)``, within its limits (its ``last_step`` and ``blocked_since`` updated);
        it holds where the others wall it in, up to HELD_CYCLES (then FormationError)."""
        if np.linalg.norm(goal - here) < 0.5:
            self.last_step[i] = 0.0
            return goal
        p = self.params
        step = min(self.max_step, self.last_step[i] + self.max_dstep)
        try:
            path = partial_path(self.maps, i, cells, here, goal, p.engine, p.window_margin_cells, self.keep_radius,
                                leader=i == self.lead, until_xy_cells=step)
        except Unreachable as e:
            # the others' keep-out may wall a vehicle in for a cycle or two in a dense formation: it holds
            first = self.blocked_since.setdefault(i, c)
            if c - first >= HELD_CYCLES:
                raise FormationError(f"cycle {c} (t = {c * p.cycle_s:.0f} s): {self.names[i]} {e} "
                                     f"(terrain and the other vehicles' safe distance close the way"
                                     f"{f' since cycle {first}' if c > first else ''})") from None
            self.last_step[i] = 0.0
            return np.array(here, dtype=float)
        self.blocked_since.pop(i, None)
        new = advance_along(path, step, self.max_climb, self.max_descent, self.grid.occupied)
        self.last_step[i] = float(np.linalg.norm(new - here))
        return new

    @property
    def route_done(self) -> bool:
        """The leader's route goal has reached the route's end."""
        return self.at >= self.s[-1]

    @property
    def fraction_done(self) -> float:
        """How far along the route the leader's goal is, 0 to 1."""
        return self.at / self.s[-1] if self.s[-1] > 0 else 1.0


def plan_formation(grid: Grid, start_ijk, goal_ijk, params: FormationParams, progress=None,
                   only_cycles: int | None = None, now: FormationNow | None = None, workers: int = 1) -> FormationPlan:
    """Plan the whole formation flight from the leader's start to its goal.

    The followers start at their nominal places about the leader's start (snapped to free cells); or,
    for a formation in flight (``now``), every vehicle where it is with its velocity, the trajectories
    starting at that velocity (the leader's route from ``start_ijk``, the cell it is in).
    ``progress(cycle, fraction_done)`` is called after each cycle when given. ``only_cycles`` stops
    after that many cycles (to time them) and returns the plan so far, without trajectories. ``workers`` > 1
    splits each cycle's vehicles over that many forked processes (:mod:`planner.cycle_workers`; from
    MIN_VEHICLES on): the same plan, sooner on as many cores.
    Raises FormationError (when, where, which vehicles) instead of returning an unsafe plan.
    """
    params.validate()
    terrain = grid
    grid = clearance_grid(grid, params.min_clearance_cells)
    for name, p in (("start", start_ijk), ("goal", goal_ijk)):
        if terrain.contains(p) and terrain.is_free(p) and not grid.is_free(p):
            raise FormationError(f"{name} {tuple(p)} is closer to the terrain than the "
                                 f"{params.min_clearance_cells:g}-cell clearance")
    t0 = time.perf_counter()
    distance_m = distance_to_obstacles_m(grid.occupied, grid.cell_m)  # the route's W and every cycle's W_i
    route = plan(grid, start_ijk, goal_ijk, params.fm2, distance_m).path.points_ijk
    route_s = time.perf_counter() - t0
    check_fits(grid, params.shape)
    loop = _CycleLoop(grid, terrain, route, params, None if now is None else now.velocities_enu_mps, distance_m)
    ends = [("at its goal", route[-1], _end_heading(route, loop.heading))]
    for where, lead, v in ([("where it starts", route[0], loop.heading)] if now is None else []) + ends:
        check_places_fit(grid, params.shape, loop.names, where, lead, *loop.goals.places(lead, v),
                         params.safe_distance_cells)
    if now is None:
        initial = loop.initial_positions()
    else:
        initial = np.asarray(now.positions_ijk, dtype=float)
        check_separation(initial, loop.names, 0, 0.0, params.safe_distance_cells)
    with ExitStack() as stack:
        if workers > 1 and loop.n >= MIN_VEHICLES:
            loop.workers = stack.enter_context(CycleWorkers(loop, workers))
        return _cycles(loop, terrain, params, route, route_s, initial, progress, only_cycles, now)


def _cycles(loop: _CycleLoop, terrain: Grid, params: FormationParams, route: np.ndarray, route_s: float,
            initial: np.ndarray, progress, only_cycles: int | None, now: FormationNow | None) -> FormationPlan:
    """The loop of cycles from ``initial`` positions to the goal (see :func:`plan_formation`)."""
    positions = initial
    cycles: list[CycleRecord] = []
    settle = 0  # cycles since the leader's partial goal reached the route's end
    for c in range(1, params.max_cycles + 1):
        rec = loop.cycle(c, positions)
        positions = rec.positions
        cycles.append(rec)
        if progress is not None:
            progress(c, loop.fraction_done)
        gaps = np.linalg.norm(positions - rec.partial_goals, axis=1)
        if loop.route_done and np.all(gaps < 1.0):
            break
        if loop.route_done:
            settle += 1
            if settle > SETTLE_CYCLES:
                k = int(np.argmax(gaps))
                raise FormationError(f"cycle {c} (t = {c * params.cycle_s:.0f} s): the leader's route ended "
                                     f"{SETTLE_CYCLES} cycles ago but {loop.names[k]} at {fmt_point(positions[k])} is "
                                     f"still {gaps[k]:.1f} cells from its place {fmt_point(rec.partial_goals[k])}")
        if only_cycles is not None and len(cycles) >= only_cycles:
            result = FormationPlan(terrain, params, route, initial, cycles, loop.names, route_seconds=route_s)
            return with_trajectories(result, now) if now is not None else result
    else:
        raise FormationError(f"the formation did not reach the goal in {params.max_cycles} cycles")
    return with_trajectories(FormationPlan(terrain, params, route, initial, cycles, loop.names, route_seconds=route_s), now)


def _end_heading(route: np.ndarray, default_xy: np.ndarray) -> np.ndarray:
    """The unit x-y direction of the route's last horizontal move (``default_xy`` if it has none)."""
    d = route[-1, :2] - route[:-1, :2]
    moved = np.flatnonzero(np.linalg.norm(d, axis=1) > 1e-9)
    if not len(moved):
        return default_xy
    v = d[moved[-1]]
    return v / np.linalg.norm(v)


def with_trajectories(result: FormationPlan, now: FormationNow | None = None) -> FormationPlan:
    """The plan with its time-stamped trajectories, kept within the limits (from ``now``'s velocities when
    it starts in flight; at rest otherwise); they end at rest at the last cycle."""
    v0 = None if now is None else now.velocities_enu_mps
    trajectories, slowdown = fit_to_limits(trajectories_from_cycles(result, start_velocity_enu_mps=v0),
                                           result.params.limits, rest_at_start=now is None)
    return replace(result, trajectories=trajectories, slowdown=slowdown)


def vehicle_speed_map(fp: FormationPlan, cycle_index: int, vehicle: int) -> np.ndarray:
    """``W_i`` of ``vehicle`` at the start of cycle ``cycle_index`` (whole map; for figures)."""
    from planner.fm2 import velocity_map

    params = fp.params
    grid = clearance_grid(fp.grid, params.min_clearance_cells)
    before = fp.initial_positions if cycle_index == 0 else fp.cycles[cycle_index - 1].positions
    extra = np.zeros(grid.shape, dtype=bool)
    for k, p in enumerate(np.rint(before).astype(int)):
        if k != vehicle:
            extra[tuple(p)] = True
    return velocity_map(grid.with_obstacles(extra), w_params(params, params.shape.has_leader and vehicle == 0))






