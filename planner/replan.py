"""Replanning a formation in flight (pure): the plan from where the vehicles are, with new obstacles or
a new goal, and the setpoints that carry each vehicle from what it is flying now into the new plan
without a jump in position or velocity, within its limits.

The paper leaves it for later ("executed even in real time for dynamic environments"); here a replan
is the same FM² route and cycle loop as a plan, started from the formation's present state
(:class:`planner.formation_model.FormationNow`) instead of the nominal places at rest.
"""

from __future__ import annotations

import numpy as np

from planner.formation import plan_formation
from planner.formation_model import FormationError, FormationNow, FormationParams, FormationPlan, VehicleLimits
from planner.grid import Grid
from planner.partial_paths import clearance_grid
from planner.trajectory import Trajectory, limit_ratios

SAMPLE_S = 0.1
#: New obstacle cells this close to a vehicle (cells) are left free, so that it can fly out of them.
FREE_AROUND_CELLS = 1.5
#: The shortest blend into a new plan, and how many times it may be lengthened (x1.5) to keep the limits.
MIN_BLEND_S, BLEND_TRIES = 2.0, 12


def nearest_free_cell(grid: Grid, point_ijk) -> tuple[int, int, int]:
    """The free cell of ``grid`` nearest the index-space point (its own cell when free); FormationError
    when the grid has none."""
    cell = np.clip(np.rint(np.asarray(point_ijk, dtype=float)).astype(int), 0, np.array(grid.shape) - 1)
    if grid.is_free(cell):
        return tuple(int(v) for v in cell)
    for r in range(1, max(grid.shape)):
        lo, hi = np.maximum(cell - r, 0), np.minimum(cell + r + 1, grid.shape)
        box = ~grid.occupied[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        if box.any():
            idx = np.argwhere(box) + lo
            best = idx[int(np.argmin(np.linalg.norm(idx - cell, axis=1)))]
            return tuple(int(v) for v in best)
    raise FormationError("no free cell left on the map")


def replan_formation(grid: Grid, now: FormationNow, goal_ijk, params: FormationParams,
                     obstacles: np.ndarray | None = None, first_cycles: int | None = None) -> FormationPlan:
    """The formation's plan from ``now`` (every vehicle's position and velocity) to ``goal_ijk``, over
    ``grid`` with the bool mask ``obstacles`` (shape as the grid: new no-fly zones, a lost vehicle's
    reach) also occupied, but for the cells next to a vehicle (it must be able to leave them). The leader's route starts from the free cell nearest the leader (the clearance
    counted). With ``first_cycles``, only that many cycles (when the route is longer): the first part of
    the plan, the same as the whole one's first cycles, its trajectories ending at rest; a plan with fewer
    cycles is the whole one. Raises FormationError (or PlanningError) when no safe plan exists."""
    if obstacles is not None and obstacles.any():
        # a vehicle already inside the new cells (a zone's clearance dropped over it) must be able to leave
        obstacles = obstacles & ~_around(grid.shape, now.positions_ijk, FREE_AROUND_CELLS)
    goal = tuple(int(v) for v in goal_ijk)
    if obstacles is not None and grid.contains(goal) and obstacles[goal] and grid.is_free(goal):
        # said as it is: a zone over the goal (the merged grid would call it terrain)
        raise FormationError(f"the goal {goal} lies inside the new obstacle (a zone, or a lost vehicle's reach): "
                             f"give a goal outside it")
    g = grid.with_obstacles(obstacles) if obstacles is not None and obstacles.any() else grid
    lead = 0 if params.shape.has_leader else None
    here = now.positions_ijk[lead] if lead is not None else now.positions_ijk.mean(axis=0)
    start = nearest_free_cell(clearance_grid(g, params.min_clearance_cells), here)
    return plan_formation(g, start, goal, params, only_cycles=first_cycles, now=now)


def _around(shape, points_ijk: np.ndarray, radius: float) -> np.ndarray:
    """Bool mask of ``shape``: the cells within ``radius`` cells of any of ``points_ijk (n, 3)``."""
    out = np.zeros(shape, dtype=bool)
    r = int(np.ceil(radius))
    for p in np.asarray(points_ijk, dtype=float):
        lo = np.maximum(np.floor(p).astype(int) - r, 0)
        hi = np.minimum(np.ceil(p).astype(int) + r + 1, shape)
        idx = np.indices(hi - lo).reshape(3, -1).T + lo
        near = idx[np.linalg.norm(idx - p, axis=1) <= radius]
        out[tuple(near.T)] = True
    return out


def cylinder_cells(grid: Grid, centre_enu_m, radius_m: float) -> np.ndarray:
    """Bool mask shaped as ``grid``: every cell of the columns whose centre lies within ``radius_m`` of the
    ENU point ``centre_enu_m`` (horizontally; full height)."""
    ij = np.indices(grid.shape[:2]).reshape(2, -1).T
    centres = grid.index_to_enu(np.c_[ij, np.zeros(len(ij))])
    d = np.linalg.norm(centres[:, :2] - np.asarray(centre_enu_m, dtype=float)[:2], axis=1).reshape(grid.shape[:2])
    return np.repeat((d <= radius_m)[:, :, None], grid.shape[2], axis=2)


def _hermite(p0, v0, p1, v1, T: float, t: np.ndarray) -> np.ndarray:
    """``(len(t), 3)`` positions of the cubic from (p0, v0) at 0 to (p1, v1) at ``T``."""
    s = (t / T)[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * p0 + h10 * T * v0 + h01 * p1 + h11 * T * v1


def sample(tr: Trajectory, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), velocity (3,)) of ``tr`` at ``t_s``, linear between samples, held at the ends."""
    t = np.clip(t_s, tr.t_s[0], tr.t_s[-1])
    p = np.array([np.interp(t, tr.t_s, tr.position_enu_m[:, a]) for a in range(3)])
    v = np.array([np.interp(t, tr.t_s, tr.velocity_enu_mps[:, a]) for a in range(3)])
    return p, v


def blend_into(p0, v0, tr: Trajectory, limits: VehicleLimits, min_s: float = MIN_BLEND_S) -> Trajectory:
    """``tr`` with its first seconds replaced by a cubic from the setpoint being flown, ``p0 (3,)`` ENU m with
    velocity ``v0 (3,)``: position and velocity continuous at t = 0, where ``tr`` is joined, and at the
    join. The blend is lengthened until every sample keeps the limits (speed, climb, acceleration)."""
    p0, v0 = np.asarray(p0, dtype=float), np.asarray(v0, dtype=float)
    T = max(min_s, 2 * SAMPLE_S)
    long_enough = tr.t_s[-1] >= T  # else (the vehicle is past most of it) the blend goes to its end, held there
    for _ in range(BLEND_TRIES):
        joins_at_end = long_enough and T >= tr.t_s[-1]
        if joins_at_end:
            T = float(tr.t_s[-1])
        p1, v1 = sample(tr, T)
        tb = np.arange(0.0, T, SAMPLE_S)
        tb = tb[tb < T - 1e-6]
        head = _hermite(p0, v0, p1, v1, T, tb)
        if len(tb) < 3 or limit_ratios(np.append(tb, T), np.vstack([head, p1])[None], limits).max() <= 1.0 \
                or joins_at_end:
            break
        T *= 1.5
    tail = tr.t_s > T + 1e-9
    t = np.concatenate([tb, [T], tr.t_s[tail]])
    p = np.vstack([head, p1, tr.position_enu_m[tail]])
    vh = np.gradient(np.vstack([head, p1]), np.append(tb, T), axis=0) if len(tb) > 1 else np.array([v0, v1])
    vh[0], vh[-1] = v0, v1
    v = np.vstack([vh, tr.velocity_enu_mps[tail]])
    return Trajectory(t, p, v)


def brake(p0, v0, limits: VehicleLimits) -> Trajectory:
    """From ``p0 (3,)`` ENU m at ``v0 (3,)`` to rest along a straight line, at the vehicle's horizontal and
    vertical accelerations (the hold when a new zone lies ahead sooner than a replan can come)."""
    p0, v0 = np.asarray(p0, dtype=float), np.asarray(v0, dtype=float)
    vz_acc = limits.max_accel_down_mps2 if v0[2] > 0 else limits.max_accel_up_mps2
    t_stop = max(np.linalg.norm(v0[:2]) / limits.max_accel_mps2, abs(v0[2]) / vz_acc, SAMPLE_S)
    t = np.arange(0.0, t_stop + SAMPLE_S, SAMPLE_S)
    tau = np.minimum(t, t_stop)[:, None]
    p = p0 + v0 * tau - 0.5 * (v0 / t_stop) * tau**2  # constant deceleration, every axis stopping together
    v = v0 * (1 - tau / t_stop)
    return Trajectory(t, p, v)
