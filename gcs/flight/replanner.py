"""Replanning while the formation flies offboard: events in, new setpoints out, without a stop.

On an event (a zone, a new goal, a follower lost) the formation is replanned in a worker process from
where the vehicles will be at the switch: each one's flown position carried on by the old plan until
then, with the old plan's velocity there. The switch comes ``lead_s`` (wall) after the event, an
estimate of the replan's time kept from the last ones; a plan that is late is joined where it has got
to. Each vehicle is blended from the setpoint it is flying into its new trajectory (position and
velocity continuous, within its limits: :func:`planner.replan.blend_into`). When the old plan would take
a vehicle into a new zone before the switch, every vehicle brakes to a hold first and the replan
starts from there. A replan that finds no way aborts the flight (hold, then land or return).
"""

from __future__ import annotations

import asyncio
import logging
import time
from concurrent.futures import Future
from dataclasses import dataclass, replace

import numpy as np

from gcs.flight.ending import bring_down
from gcs.flight.errors import FlightAborted
from gcs.flight.events import EventInbox, EventKind, FlightEvent, LostPolicy, ReplanRecord
from gcs.flight.frames import trajectory_to_vehicle_ned
from gcs.protocol.geo import enu_velocity_to_ned, ned_to_enu
from gcs.protocol.tasks import cancel_and_collect
from gcs.protocol.px4 import FlightMode
from gcs.vehicles.offboard import Follow
from planner.errors import PlanningError
from planner.formation_model import FormationNow
from planner.replan import blend_into, brake, cylinder_cells, replan_formation
from planner.shapes import Shape
from planner.trajectory import Trajectory

logger = logging.getLogger(__name__)

#: The first replan's expected time (wall s) before one has been measured, and the margin over the last one.
FIRST_LEAD_S, LEAD_MARGIN, MAX_LEAD_S = 0.6, 1.2, 0.9


def next_lead_s(last_replan_s: float) -> float:
    """How long after an event the next switch is set (wall s): the last replan's time with a margin, within
    0.2 s and MAX_LEAD_S (a later plan is joined where it has got to: the blend takes up the difference)."""
    return min(MAX_LEAD_S, max(0.2, LEAD_MARGIN * last_replan_s))
#: A follower whose position is older than LOST_POSITION_PERIODS of its own position periods (measured on its
#: link), and at least STALE_POSITION_S (wall s), counts as lost when re-forming: sooner than the link's heartbeat
#: time-out, so that a fast simulator's vehicle is not taken for one flying off its trajectory, and never on a
#: gap a lossy link or a busy loop makes (a radio's 1 Hz positions are 5 s).
LOST_POSITION_PERIODS, STALE_POSITION_S = 5.0, 1.0


def position_lost(link, now_s: float) -> bool:
    """The vehicle's positions have stopped coming for longer than a few of its own periods."""
    t = link.telemetry
    return t.age_s(t.position_t_s, now_s) > max(STALE_POSITION_S, LOST_POSITION_PERIODS * (t.position_period_s or 0.0))
#: Vehicles' seconds beyond the switch in which the old plan must not enter a new zone (the blend, then braking).
HOLD_MARGIN_S = 6.0


#: Cycles of the first part of a replan, flown while the whole route is planned (4 s each: 80 s of flight), for
#: a formation of up to FIRST_CYCLES_VEHICLES; a larger one's first part has fewer, never below MIN_FIRST_CYCLES.
FIRST_CYCLES, FIRST_CYCLES_VEHICLES, MIN_FIRST_CYCLES = 20, 16, 3


def first_cycles(n_vehicles: int) -> int:
    """The cycles of the first part of a replan of ``n_vehicles``: a cycle's cost grows with the vehicles (each
    one's ``W_i`` holds its neighbours), so a large formation's first part is shorter, to come within the
    replan's target (:mod:`gcs.cli.bench_replan`); a hundred's is 3 cycles, 12 s of flight, while its whole
    route is planned at about 0.2 s a cycle."""
    return max(MIN_FIRST_CYCLES, min(FIRST_CYCLES, FIRST_CYCLES * FIRST_CYCLES_VEHICLES // max(1, n_vehicles)))


def replan_job(grid, now: FormationNow, goal, params, obstacles, first_cycles: int | None = None) -> object:
    """In a worker process: the new plan's :class:`ReplanResult` (its first cycles only, with
    ``first_cycles``), or the reason (str) there is none."""
    try:
        plan = replan_formation(grid, now, goal, params, obstacles, first_cycles)
    except PlanningError as e:
        return str(e)
    # only what the flight uses goes back (the grid and the cycles would be unpickled on its event loop's side)
    return ReplanResult(plan.trajectories, len(plan.cycles))


@dataclass(frozen=True)
class ReplanResult:
    """A replan's trajectories (the formation's vehicles in order) and how many cycles it took."""

    trajectories: list[Trajectory]
    n_cycles: int


@dataclass
class _Pending:
    """A replan under way: its first part (flown as soon as it comes) and the whole plan (joined after)."""

    first: Future
    whole: Future
    first_cycles: int
    causes: list[str]
    t_event: float
    t_switch: float
    held: bool
    before: np.ndarray
    outline: np.ndarray | None
    t_sent: float
    switched: bool = False


def _shift(tr: Trajectory, offset_s: float) -> Trajectory:
    """``tr`` from ``offset_s`` on, its clock starting there."""
    if offset_s <= 0:
        return tr
    keep = tr.t_s > offset_s
    if keep.sum() < 2:
        return Trajectory(np.array([0.0]), tr.position_enu_m[-1:], np.zeros((1, 3)))
    return Trajectory(tr.t_s[keep] - offset_s, tr.position_enu_m[keep], tr.velocity_enu_mps[keep])


class InFlightReplanner:
    """The formation's sources of setpoints, changed by events while it flies (see the module)."""

    def __init__(self, links, frames, plan, grid_frame, opts, log, say, pool, events=(), formation_t0_s: float = 0.0,
                 inbox: EventInbox | None = None, on_tracks=None):
        self.links, self.frames, self.plan, self.grid_frame = links, frames, plan, grid_frame
        self.opts, self.log, self.say, self.pool = opts, log, say, pool
        self.timed = sorted((e for e in events if e.at_s is not None), key=lambda e: e.at_s)
        self.queue: list[FlightEvent] = [e for e in events if e.at_s is None]
        self.formation_t0_s = formation_t0_s
        self.inbox = inbox
        self.on_tracks = on_tracks  # told the new tracks after each replan (see fly_offboard)
        self.params = plan.params
        self.goal = tuple(int(v) for v in np.rint(plan.leader_route[-1]))
        self.obstacles = np.zeros(plan.grid.shape, dtype=bool)
        self.active = list(range(len(links)))
        self.follows: list[Follow] = []
        self.pending: _Pending | None = None
        self.lead_s = FIRST_LEAD_S
        self.deferred: list[str] = []  # causes acted on before the formation phase, replanned at its start
        self.t0_s = 0.0
        self.streamer = None
        self.downs: list[asyncio.Task] = []  # lost followers being brought down while the others fly on

    async def close(self) -> None:
        """End the bring-downs of lost followers (the flight's safe end waits for every vehicle, those
        included); a failure of one is recorded in the log's events, as the safe end records its own."""
        downs, self.downs = self.downs, []
        for t, e in await cancel_and_collect(*downs):
            logger.error("%s failed: %s", t.get_name(), e, exc_info=e)
            self.log.events.append(f"{t.get_name()}: {e}")

    # ----- the flight loop's view -------------------------------------------------------------
    def start(self, follows: list[Follow], streamer) -> None:
        """The sources the flight starts with (the transfer chained to the formation, on one clock), set on
        ``streamer``, which every later change of source goes to."""
        self.follows, self.streamer = list(follows), streamer
        self.t0_s = follows[0].t0_s
        for link, f in zip(self.links, self.follows):
            streamer.set_source(link, f)

    def planned_enu(self, now: float | np.ndarray) -> np.ndarray:
        """``(n, 3)`` grid ENU setpoints at ``now`` (one time, or ``(n,)``: one per vehicle; a lost
        vehicle: where it was last heard)."""
        out = []
        at = np.broadcast_to(np.asarray(now, dtype=float), (len(self.links),))
        for k, (l, fr, f) in enumerate(zip(self.links, self.frames, self.follows)):
            if k in self.active or l.telemetry.local_ned_m is None:
                out.append(ned_to_enu(self.grid_frame, fr, f.at(float(at[k]))[0]))
            else:
                out.append(ned_to_enu(self.grid_frame, fr, np.asarray(l.telemetry.local_ned_m)))
        return np.array(out)

    def finished(self, now: float) -> bool:
        """Every active vehicle at the end of its trajectory, and no replan under way."""
        return self.pending is None and not self.queue and not self.deferred and all(self.follows[k].finished(now) for k in self.active)

    def end_wall_s(self) -> float:
        """The monotonic time at which the last active vehicle's trajectory ends."""
        return max(self._end(self.follows[k]) for k in self.active)

    def _end(self, f: Follow) -> float:
        return f.t0_s + float(f.trajectory.t_s[-1]) / f.time_scale

    # ----- events ------------------------------------------------------------------------------
    def _lost(self, now: float) -> list[FlightEvent]:
        """Followers the watch sees gone: link lost, out of offboard, battery below the threshold."""
        if self.opts.on_lost is not LostPolicy.REFORM:
            return []
        out = []
        for k in self.active:
            l, t = self.links[k], self.links[k].telemetry
            why = None
            if not l.connected or position_lost(l, l.now()):
                why = "link lost"
            elif t.mode is not FlightMode.OFFBOARD and any(c.mode is FlightMode.OFFBOARD for c in t.mode_changes):
                why = f"left offboard (now {t.mode.name if t.mode else 'unknown'})"
            elif t.battery_remaining is not None and t.battery_remaining < self.opts.battery_low:
                why = f"battery {t.battery_remaining:.0%}"
            if why is not None and k != 0:  # a lost leader ends the flight (the watch aborts it)
                out.append(FlightEvent(EventKind.LOST, f"vehicle {l.system_id}", vehicle=k, why=why))
        return out

    def _apply(self, ev: FlightEvent) -> tuple[str, np.ndarray | None]:
        """Change the plan's world by one event; (cause text, zone outline or None)."""
        if ev.kind is EventKind.ZONE:
            self.obstacles |= ev.zone_cells(self.plan.grid, self.grid_frame)
            outline = ev.zone_outline(self.plan.grid, self.grid_frame) if ev.zone_outline else None
            return f"zone {ev.name}", outline
        if ev.kind is EventKind.GOAL:
            self.goal = tuple(ev.goal_ijk)
            return f"new goal {self.goal}", None
        k = ev.vehicle
        self.active.remove(k)
        self.streamer.remove(self.links[k])
        o = self.opts  # hold it where it is, then land or return it (with the lost-link back-off if unheard)
        self.downs.append(asyncio.create_task(
            bring_down(self.links[k], o.abort_action, True, o.time_scale, self.log, o.lost_link_wait_s,
                       o.battery_critical, self.links), name=f"bring-down-{self.links[k].system_id}"))
        self._keep_away_from(k)
        self.log.events.append(f"{self.log.names[k]} lost ({ev.why}): the others re-form")
        return f"{self.log.names[k]} lost: {ev.why}", None

    def _keep_away_from(self, k: int) -> None:
        """Obstacle cells about a lost vehicle: where it was last heard, grown by the safe distance and by how
        far it may have drifted at its last velocity since then, plus the replan's own time."""
        t = self.links[k].telemetry
        if t.local_ned_m is None:
            return
        g = self.plan.grid
        here = ned_to_enu(self.grid_frame, self.frames[k], np.asarray(t.local_ned_m))
        speed = float(np.linalg.norm(t.velocity_ned_mps)) if t.velocity_ned_mps is not None else 0.0
        age_s = (self.links[k].heartbeat_age_s() or 0.0) * self.opts.time_scale + self.lead_s * self.opts.time_scale
        radius = self.opts.safe_distance_m + speed * age_s
        others = [ned_to_enu(self.grid_frame, self.frames[j], np.asarray(self.links[j].telemetry.local_ned_m))
                  for j in self.active if self.links[j].telemetry.local_ned_m is not None]
        room = min((float(np.linalg.norm(o[:2] - here[:2])) for o in others), default=np.inf) - 1.5 * g.cell_m
        if radius > room:  # a vehicle already inside the reach: the region stops short of it (it flies away)
            logger.info("%s's reach of %.0f m cut to %.0f m: the nearest vehicle of the formation is there",
                        self.log.names[k], radius, max(room, 0.0))
            radius = max(room, 0.0)
        self.obstacles |= cylinder_cells(g, here, radius)
        logger.info("keeping %.0f m from %s's last position (%.0f, %.0f)", radius, self.log.names[k], here[0], here[1])

    def step(self, now: float) -> None:
        """Events due now acted on; a finished replan switched in. Before the formation phase (the vehicles
        spreading out to their starts) a lost follower is let go at once, and the formation replanned from
        its first moment."""
        tp = (now - self.t0_s) * self.opts.time_scale
        due = [e for e in self.timed if tp >= self.formation_t0_s + e.at_s]
        self.timed = self.timed[len(due):]
        events = due + self.queue + (self.inbox.take() if self.inbox is not None else []) + self._lost(now)
        self.queue = []
        if tp < self.formation_t0_s:
            for ev in events:
                self.deferred.append(self._apply(ev)[0])
            return
        if events or self.deferred:
            self._begin(events, now, tp)
        if self.pending is not None:
            self._switch(now, tp)

    def _begin(self, events: list[FlightEvent], now: float, tp: float) -> None:
        causes, outline = self.deferred, None
        self.deferred = []
        for ev in events:
            cause, o = self._apply(ev)
            causes.append(cause)
            outline = o if o is not None else outline
        self.say(f"EVENT at {tp - self.formation_t0_s:.0f} s: {'; '.join(causes)}: replanning")
        if self.pending is not None:  # a replan under way is for the world before these events: plan again
            causes = self.pending.causes + causes
        t_event = self.pending.t_event if self.pending is not None else now
        held = self.pending.held if self.pending is not None and not self.pending.switched else False
        lead_wall = self.lead_s
        before = self._tracks(now)  # the old plan's rest, before any hold
        if not held and self._runs_into_obstacles(now, lead_wall + HOLD_MARGIN_S / self.opts.time_scale):
            held = True
            for k in self.active:
                p, v = self._setpoint_enu(k, now)
                self._set(k, brake(p, v, self.params.limits), now)
            self.say("the old plan enters the new zone before a replan can come: holding")
        t_switch = now + (0.0 if held else lead_wall)
        state = self._state_at(now, t_switch, held)
        job = (replan_job, self.plan.grid, state, self.goal, self._params(), self.obstacles.copy())
        n_first = first_cycles(len(self.active))
        first = self.pool.submit(*job, n_first)
        whole = self.pool.submit(*job)
        self.pending = _Pending(first, whole, n_first, causes, t_event, t_switch, held, before, outline,
                                time.monotonic())

    def _params(self):
        """The plan's settings for the vehicles still in the formation (a lost follower's place dropped)."""
        shape = self.params.shape
        keep = [k - 1 for k in self.active if k > 0] if shape.has_leader else list(self.active)
        return replace(self.params, shape=Shape(shape.offsets_cells[keep], shape.has_leader))

    def _setpoint_enu(self, k: int, now: float) -> tuple[np.ndarray, np.ndarray]:
        p, v = self.follows[k].at(now)
        v = np.zeros(3) if v is None else np.asarray(v)
        return ned_to_enu(self.grid_frame, self.frames[k], p), enu_velocity_to_ned(v)  # the swap is its own inverse

    def _state_at(self, now: float, t_switch: float, held: bool) -> FormationNow:
        """Where the active vehicles will be at ``t_switch``: flown now, carried on by their sources."""
        pos, vel = [], []
        for k in self.active:
            l = self.links[k]
            p_now, _ = self._setpoint_enu(k, now)
            p_sw, v_sw = self._setpoint_enu(k, t_switch if not held else t_switch + 1e6)
            flown = (ned_to_enu(self.grid_frame, self.frames[k], np.asarray(l.telemetry.local_ned_m))
                     if l.telemetry.local_ned_m is not None else p_now)
            pos.append(flown + (p_sw - p_now))
            vel.append(np.zeros(3) if held else v_sw)
        return FormationNow(self.plan.grid.enu_to_index(np.array(pos)), np.array(vel))

    def _source_enu(self, k: int, walls_s: np.ndarray) -> np.ndarray:
        """``(N, 3)`` grid ENU of vehicle ``k``'s source at the monotonic times ``walls_s`` (one conversion)."""
        f = self.follows[k]
        ned = f.trajectory.positions((np.asarray(walls_s) - f.t0_s) * f.time_scale)
        return ned_to_enu(self.grid_frame, self.frames[k], ned)

    def _tracks(self, t_from: float, step_s: float = 1.0) -> np.ndarray:
        """``(n_active, T, 3)`` grid ENU of the active vehicles' sources from wall time ``t_from`` until the last
        of them ends (each held at its end), every ``step_s`` of the vehicles' seconds."""
        end = max(t_from, self.end_wall_s())
        walls = np.arange(t_from, end + 1e-9, step_s / self.opts.time_scale)
        return np.stack([self._source_enu(k, walls) for k in self.active])

    def _runs_into_obstacles(self, now: float, within_wall_s: float) -> bool:
        """True when an active vehicle's present source enters a new obstacle cell within the time given."""
        g = self.plan.grid
        for k in self.active:
            cells = g.enu_to_cell(self._source_enu(k, np.arange(now, now + within_wall_s, 0.1 / self.opts.time_scale)))
            inside = np.all((cells >= 0) & (cells < np.array(g.shape)), axis=1)
            if self.obstacles[tuple(cells[inside].T)].any():
                return True
        return False

    def _set(self, k: int, tr: Trajectory, now: float) -> None:
        f = Follow(trajectory_to_vehicle_ned(tr, self.grid_frame, self.frames[k]), now, self.opts.time_scale)
        self.follows[k] = f
        self.streamer.set_source(self.links[k], f)

    def _switch(self, now: float, tp: float) -> None:
        """The first part of a replan flown once it has come and the switch time is here; the whole plan
        joined once it has come after it."""
        pd = self.pending
        if not pd.switched:
            if not pd.first.done() or now < pd.t_switch:
                return  # ready early: the switch is where the plan starts
            result = pd.first.result()
            compute_s = time.monotonic() - pd.t_sent
            self.lead_s = next_lead_s(compute_s)
            if isinstance(result, str):
                raise FlightAborted(f"replan ({'; '.join(pd.causes)}) found no way: {result}")
            self._join(result, pd, now)
            pd.switched = True
            after = self._tracks(now)
            rec = ReplanRecord(tp - self.formation_t0_s, "; ".join(pd.causes), now - pd.t_event, compute_s, pd.held,
                               pd.before, after, pd.outline, [self.links[k].system_id for k in self.active])
            self.log.replans.append(rec)
            self.say(rec.line())
            self._tell(after, now)
            if result.n_cycles < pd.first_cycles:  # the route was short: that was the whole plan
                self.pending = None
            return
        if pd.whole.done():
            result = pd.whole.result()
            self.pending = None
            if isinstance(result, str):
                raise FlightAborted(f"replan ({'; '.join(pd.causes)}) found no way past its first part: {result}")
            self._join(result, pd, now)
            self.log.replans[-1].after_enu_m = self._tracks(now)
            self._tell(self.log.replans[-1].after_enu_m, now)
            logger.info("replan (%s): the whole route joined %.1f s after the event", "; ".join(pd.causes),
                        now - pd.t_event)

    def _tell(self, tracks: np.ndarray, now: float) -> None:
        if self.on_tracks is not None:
            self.on_tracks(tracks, now, 1.0 / self.opts.time_scale)

    def _join(self, result, pd: _Pending, now: float) -> None:
        """Every active vehicle blended from its setpoint into its trajectory of ``result`` (whose t = 0 is the
        switch time), where that trajectory has got to by now."""
        offset = (now - pd.t_switch) * self.opts.time_scale
        for j, k in enumerate(self.active):
            p, v = self._setpoint_enu(k, now)
            self._set(k, blend_into(p, v, _shift(result.trajectories[j], offset), self.params.limits), now)
