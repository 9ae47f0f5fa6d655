"""Flights as tasks of the service: ``fly`` plans a formation in a worker process, then runs the same
preflight and flight as ``fm2gcs fly`` on the vehicles it names, with a run folder of its own; ``abort``
ends it safely (hold, then land or return); so does the service's own end (SIGTERM, Ctrl-C), before it
says offline. One flight at a time: the vehicles of a flight are not free for another.

A flight does not need the broker: an outage leaves it flying; its progress and its result wait in the
bus's queue and go out when the broker is back.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.errors import GcsError
from gcs.flight.errors import PreflightRefused
from gcs.flight.events import EventInbox, EventKind, LostPolicy
from gcs.flight.fly import fly_formation
from gcs.flight.log import FlightLog
from gcs.flight.options import AbortAction, FlightOptions
from gcs.flight.preflight import PreflightOptions, not_on_the_ground
from gcs.flight.stop import FlightStop
from gcs.flight.run import prepare_flight
from gcs.jobs.flights import start_run_folder
from gcs.jobs.run_log import run_log
from gcs.report.flight_report import report_flight
from gcs.service.bus import Bus, Outgoing
from gcs.service.deconflict import TrajectoryMessage, least_delay
from gcs.service.map_message import map_message, zone_dict, zone_on_map
from gcs.service.planning import PlacedPlan, formation_job
from gcs.files.errors import FileFormatError
from gcs.jobs.events_file import check_events, events_of
from gcs.service.schema import AnswerStatus, FlyRequest, ReplanRequest
from gcs.protocol.geo import EnuFrame
from gcs.vehicles.link import MavlinkSocket, VehicleLink
from gcs.vehicles.tlog import TlogWriter

logger = logging.getLogger(__name__)

#: How late after its request a formation may start, in the vehicles' time (the take-off and the spreading
#: out to the starts come first), and the steps in which that window is checked against other fleets.
START_WINDOW_S, START_STEP_S = 120.0, 10.0


@dataclass
class ActiveFlight:
    """The flight in progress: its request, its vehicles, its task and what it has flown so far."""

    request_id: str
    sysids: tuple[int, ...]
    task: asyncio.Task | None = None
    log: FlightLog | None = None
    out: Path | None = None
    inbox: EventInbox = field(default_factory=EventInbox)
    tracks: list[str] = field(default_factory=list)  # topics of its published trajectories, cleared at its end
    stop: FlightStop = field(default_factory=FlightStop)
    plan: object | None = None  # the placed FormationPlan, once the preflight has passed
    frame: EnuFrame | None = None  # where the plan's grid lies on the Earth, from then on
    zones_on_map: list[dict] = field(default_factory=list)  # its zones, as the map shows them
    ground_amsl_m: object = None  # its ground finer than its grid's layers (a DEM's), for the map


def pick_vehicles(req: FlyRequest, links: dict[int, VehicleLink]) -> list[VehicleLink] | str:
    """The links a flight asks for (or the lowest connected system ids), or why it cannot have them."""
    n = req.n_vehicles
    connected = sorted(sid for sid, link in links.items() if link.connected)
    if req.vehicles is None:
        free = [sid for sid in connected if not_on_the_ground(links[sid]) is None]
        if len(free) < n:
            busy = [why for sid in connected if (why := not_on_the_ground(links[sid]))]
            return (f"fly: {n} vehicles needed, {len(free)} connected on the ground ({free})"
                    + (f"; {'; '.join(busy)}" if busy else ""))
        return [links[sid] for sid in free[:n]]
    if len(req.vehicles) != n:
        return f"fly: vehicles: {len(req.vehicles)} given for a formation of {n}"
    if len(set(req.vehicles)) != n:
        return f"fly: vehicles: {list(req.vehicles)} names one twice"
    missing = [sid for sid in req.vehicles if sid not in connected]
    if missing:
        return f"fly: no connected vehicle {missing} (connected {connected})"
    busy = [why for sid in req.vehicles if (why := not_on_the_ground(links[sid]))]
    if busy:
        return "fly: " + "; ".join(busy)
    return [links[sid] for sid in req.vehicles]


class FlightDesk:
    """The service's flights: started by a request, aborted by one, all ended when the service ends."""

    def __init__(self, cfg, bus: Bus, sockets: list[MavlinkSocket], answer, counters, pool, others) -> None:
        self.cfg = cfg
        self.bus = bus
        self.sockets = sockets
        self.answer = answer          # answer(target, request_id, AnswerStatus, detail, **extra)
        self.counters = counters
        self.pool = pool              # () -> the process pool the formation is planned in
        self.others = others          # () -> the other fleets' trajectories heard (HeardTrajectory)
        self.active: ActiveFlight | None = None
        self.uploaded_fences: dict[int, list] = {}  # sysid -> the zones of the fence last uploaded to it, for the map

    def busy_with(self, sysid: int) -> str | None:
        """The id of the flight that holds vehicle ``sysid``, if one does."""
        a = self.active
        return a.request_id if a is not None and sysid in a.sysids else None

    def in_progress(self) -> str | None:
        """Why no flight may start now (one is in progress, its safe end included), or None."""
        if self.active is not None:
            return f"fly: flight {self.active.request_id} is in progress (one at a time)"
        return None

    def start(self, target, req: FlyRequest, links: list[VehicleLink]) -> str | None:
        """Start the flight (its answers go to ``target``); or why not (None: started)."""
        if self.active is not None:
            return self.in_progress()
        self.active = ActiveFlight(req.id, tuple(l.system_id for l in links))
        self.active.task = asyncio.get_running_loop().create_task(self._fly(target, req, links, self.active))
        self.active.stop.flight_task = self.active.task
        return None

    def abort(self, flight_id: str | None, why: str) -> tuple[ActiveFlight, str] | str:
        """Stop the flight in progress (its safe end runs in its task; an abort while it runs leaves it running)
        and say what was done (or what the safe end waits for); or why there is none to abort."""
        a = self.active
        if a is None or a.task is None or a.task.done():
            return "abort: no flight in progress"
        if flight_id is not None and flight_id != a.request_id:
            return f"abort: the flight in progress is {a.request_id}, not {flight_id}"
        return a, a.stop.ask(why)

    def replan(self, req: ReplanRequest) -> str | None:
        """Hand a zone or a new goal to the flight in progress (None), or say why not."""
        a = self.active
        if a is None or a.task is None or a.task.done() or a.log is None:
            return "replan: no flight in the air"
        if req.flight is not None and req.flight != a.request_id:
            return f"replan: the flight in progress is {a.request_id}, not {req.flight}"
        if a.plan is None:
            return "replan: the flight has no plan yet"
        try:  # checked as fm2gcs fly --events checks a file's, before anything is handed to the flight
            evs = events_of(req.zone, list(req.goal) if req.goal else None, f"replan {req.id}", self.cfg.zone_clearance_m)
            check_events(evs, a.plan.grid, f"replan {req.id}")
        except FileFormatError as e:
            return str(e)
        for ev in evs:
            a.inbox.put(ev)
            if ev.kind is EventKind.ZONE and a.frame is not None:
                a.zones_on_map.append(zone_on_map(ev, a.plan.grid, a.frame))
        if any(ev.kind is EventKind.ZONE for ev in evs):
            self._publish_map(a)
        return None

    def _publish_map(self, a: ActiveFlight) -> None:
        """The flight's ground and zones, retained for the web page (:mod:`gcs.service.map_message`)."""
        body = json.dumps(map_message(a.request_id, a.plan.grid, a.frame, a.zones_on_map, a.ground_amsl_m)).encode()
        self.bus.send(Outgoing(self.bus.topics.map, body, 1, True))

    async def end_all(self) -> None:
        """Stop the flight in progress and wait for its safe end, which follows the vehicles down; a signal
        meanwhile says what it waits for, and only an operator's third in quick succession abandons it
        (:class:`gcs.flight.stop.FlightStop`)."""
        a = self.active
        if a is None or a.task is None:
            return
        if not a.task.done():
            logger.info("the service is ending: flight %s holds, then comes down", a.request_id)
            self.abort(None, "service stopped")
        while not a.task.done():
            try:
                await asyncio.wait([a.task])
            except asyncio.CancelledError:  # a signal again: the flight's stop says what it waits for
                asyncio.current_task().uncancel()
                a.stop.ask("a signal", operator_signal=True)

    def _publish(self, target, req: FlyRequest, status: AnswerStatus, detail: str, **extra) -> None:
        body = json.dumps({"id": req.id, "status": status.value, "detail": detail, **extra}, default=str).encode()
        if status is AnswerStatus.PROGRESS:
            self.bus.send(Outgoing(self.bus.topics.flight_progress(req.id), body, 1))
        elif status is not AnswerStatus.ACCEPTED:
            self.bus.send(Outgoing(self.bus.topics.flight_result(req.id), body, 1, True))
        self.answer(target, req.id, status, detail, **extra)

    async def _fly(self, target, req: FlyRequest, links: list[VehicleLink], flight: ActiveFlight) -> None:
        sysids = [l.system_id for l in links]
        tlog = TlogWriter(None)
        try:
            ground = self._ground_of(req, links)
            self._publish(target, req, AnswerStatus.ACCEPTED, f"fly {self._where_to(req)} on vehicles {sysids}: planning")
            plan = await asyncio.get_running_loop().run_in_executor(self.pool(), formation_job, req.model_dump(), ground)
            if isinstance(plan, dict):
                raise GcsError(f"plan: {plan['error']}")
            origin, fence, zones = None, [], ()
            if isinstance(plan, PlacedPlan):  # a flight to a place: its grid lies where the map says
                flight.ground_amsl_m = plan.ground_amsl_m
                plan, origin, fence, zones = plan.plan, plan.origin, plan.fence, plan.zones
            for s in self.sockets:
                s.tlog = tlog
            opts = FlightOptions(rate_hz=self.cfg.setpoint_rate_hz, time_scale=self.cfg.time_scale,
                                 abort_action=AbortAction(req.abort_action), on_lost=LostPolicy(req.on_lost),
                                 safe_distance_m=plan.params.safe_distance_cells * plan.grid.cell_m)
            plan, place, spread = await prepare_flight(links, plan, origin, None, opts,
                                               PreflightOptions(endurance_s=self.cfg.endurance_s), fence=fence)
            if fence:  # the preflight gave the vehicles this fence in place of any uploaded before
                for sid in sysids:
                    self.uploaded_fences.pop(sid, None)
            flight.zones_on_map = [zone_dict(z) for z in zones] + [
                zone_dict(z, f"vehicle {sid}'s fence") for sid in sysids for z in self.uploaded_fences.get(sid, ())]
            wait_s = await asyncio.to_thread(self._wait_to_keep_clear, plan, place, self.others())
            if wait_s > 0:
                self._publish(target, req, AnswerStatus.PROGRESS, f"waiting {wait_s:.0f} s before take-off to keep "
                              f"clear of the other fleets' trajectories")
                await asyncio.sleep(wait_s)
            out = start_run_folder(self._run_folder(req.id), plan, place)
            tlog.attach(out / "flight.tlog")
            flight.log, flight.out, flight.plan, flight.frame = FlightLog(plan.vehicle_names), out, plan, place.frame
            self._publish_map(flight)
            with run_log(out, mode="w"):
                logger.info("flight %s: preflight passed on vehicles %s, plan placed with %s", req.id, sysids, place.how)
                await self._fly_formation(target, req, links, plan, place, spread, opts, flight.log)
                summary, lines = await asyncio.to_thread(report_flight, out, flight.log, plan, opts)
            self.counters["flights_done" if summary.ok else "flights_aborted"] += 1
            status = AnswerStatus.RESULT if summary.ok else AnswerStatus.ERROR
            detail = "flown" if summary.ok else f"aborted: {summary.aborted}"
            self._publish(target, req, status, f"fly: {detail}; " + "; ".join(summary.end_states), run_folder=str(out),
                          summary={k: v for k, v in summary.__dict__.items()}, lines=lines)
        except asyncio.CancelledError:
            self.counters["flights_cancelled"] += 1
            self._publish(target, req, AnswerStatus.ERROR, f"fly: cancelled {self._armed_or_not(flight)}")
        except (GcsError, PreflightRefused, OSError) as e:
            self.counters["flights_refused" if flight.log is None else "flights_failed"] += 1
            logger.info("flight %s ended: %s", req.id, e)
            self._publish(target, req, AnswerStatus.ERROR, f"fly: {e}; {self._armed_or_not(flight)}")
        except Exception as e:  # a bug of ours: its traceback, an answer, and the service goes on
            logger.exception("flight %s failed in our own code", req.id)
            self._publish(target, req, AnswerStatus.ERROR, f"fly: internal error: {type(e).__name__}: {e}; "
                          f"{self._armed_or_not(flight)}")
        finally:
            for s in self.sockets:
                s.tlog = None
            tlog.close()
            for topic in flight.tracks:  # the flight is over: its trajectories are no one's to keep clear of
                self.bus.send(Outgoing(topic, b"", 1, True))
            self.active = None

    def _where_to(self, req: FlyRequest) -> str:
        if req.goal_geo is None:
            return f"{req.case} from {req.start} to {req.goal}"
        over = Path(self.cfg.dem).name if self.cfg.dem else "flat ground at the leader's home"
        return f"to {req.goal_geo[0]:.6f}, {req.goal_geo[1]:.6f}, {req.goal_geo[2]:g} m above the ground, over {over}"

    def _ground_of(self, req: FlyRequest, links: list[VehicleLink]) -> dict | None:
        """What a flight to a place plans over (:func:`gcs.service.planning.formation_job`); None for the paper's."""
        if req.goal_geo is None:
            return None
        home = links[0].telemetry.home
        if home is None:
            raise GcsError(f"vehicle {links[0].system_id} (the leader) has not said where its home is")
        return {"dem": self.cfg.dem, "zones": list(self.cfg.zones), "cell_m": self.cfg.map_cell_m,
                "clearance_m": self.cfg.zone_clearance_m, "home": (home.lat_deg, home.lon_deg, home.alt_amsl_m)}

    @staticmethod
    def _armed_or_not(flight: ActiveFlight) -> str:
        """What the vehicles went through, for an answer on a flight that ended without its report."""
        if flight.log is None:
            return "before take-off; nothing was armed"
        if flight.log.end_states:
            return "after take-off; " + "; ".join(f"vehicle {sid}: {s}" for sid, s in zip(flight.sysids,
                                                                                           flight.log.end_states))
        return "after take-off; the vehicles' end is not known"

    def _wait_to_keep_clear(self, plan, place, others: list) -> float:
        """Wall seconds to wait before take-off so that each vehicle's formation trajectory keeps the safe
        distance from ``others`` (the other fleets' published ones), for any start within START_WINDOW_S (the
        climb and the spreading out to the starts are not checked); GcsError saying where and when if no wait
        up to ``max_delay_s`` does."""
        if not others:
            return 0.0
        now, scale = time.time(), self.cfg.time_scale
        starts = now + np.arange(0.0, START_WINDOW_S / scale + 1e-9, START_STEP_S / scale)
        own = []
        for tr in plan.trajectories:
            lla = place.frame.to_geodetic(tr.position_enu_m)
            own += [(s + tr.t_s / scale, lla) for s in starts]
        delay, conflict = least_delay(own, others, self.cfg.safe_distance_m, self.cfg.max_delay_s)
        if delay is None:
            raise GcsError(f"the formation would come within {conflict.describe()} (safe distance "
                           f"{self.cfg.safe_distance_m:g} m; no wait up to {self.cfg.max_delay_s:g} s clears it)")
        return delay

    async def _fly_formation(self, target, req, links, plan, place, spread, opts, log: FlightLog) -> None:
        """fly_formation, its progress lines published; a cancel (abort, the service's end) has already held and
        brought every vehicle down when it returns here."""
        def say(text: str) -> None:
            logger.info("flight %s: %s", req.id, text)
            self._publish(target, req, AnswerStatus.PROGRESS, text)

        try:
            await fly_formation(links, plan, place.frame, opts, say, log, inbox=self.active.inbox, pool=self.pool(),
                                stop=self.active.stop, spread=spread,
                                on_tracks=lambda tr, t0, step: self._publish_tracks(req, links, place.frame, tr, t0, step))
        except asyncio.CancelledError:
            asyncio.current_task().uncancel()  # the safe end is done: report it

    def _publish_tracks(self, req: FlyRequest, links, frame, tracks_enu_m: np.ndarray, t0_monotonic_s: float,
                        step_wall_s: float) -> None:
        """Each vehicle's track as the formation flies it, a retained trajectory in space and time (as plans
        are), so that other fleets' services keep their plans clear of it."""
        t0 = time.time() - time.monotonic() + t0_monotonic_s
        t = [round(t0 + k * step_wall_s, 3) for k in range(tracks_enu_m.shape[1])]
        if len(t) < 2:
            return
        for link, track in zip(links, tracks_enu_m):
            lla = frame.to_geodetic(track)
            msg = TrajectoryMessage(fleet=self.cfg.fleet, id=f"{req.id}-{link.system_id}", t_unix_s=t,
                                    lla=[(round(float(a), 7), round(float(b), 7), round(float(c), 2)) for a, b, c in lla])
            topic = self.bus.topics.trajectory(msg.id)
            self.bus.send(Outgoing(topic, msg.model_dump_json().encode(), 1, True))
            if topic not in self.active.tracks:
                self.active.tracks.append(topic)

    def _run_folder(self, flight_id: str) -> Path:
        return Path(self.cfg.runs_dir) / f"{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}-{flight_id}"
