"""``fm2gcs serve``: one long-running asyncio process with the fleet on an MQTT bus.

It listens on the configured MAVLink connections (vehicles appear, are lost and come back while it
runs), publishes each vehicle's state, status and events, and answers requests (the schema in
:mod:`gcs.service.schema`) on the request's MQTT 5 response topic with its correlation data, or its
``reply_to``, or the fleet's responses topic. A request that is malformed, too large, for an unknown
vehicle or not allowed gets an error answer, is counted, and is never acted on. It keeps running
through vehicle loss, bad messages and broker outages; cancelled (SIGTERM, Ctrl-C), it ends the flight
in progress safely (:mod:`gcs.service.flying`: hold, then land or return), says ``offline`` and ends.
"""

from __future__ import annotations

import asyncio
import json
import logging
import re
import uuid
from collections import Counter
from contextlib import AsyncExitStack

from gcs.errors import GcsError
from gcs.service.bus import Bus, Outgoing
from gcs.service.config import ServiceConfig
from gcs.service.deconflict import TrajectoryMessage, least_delay, timed_track
from gcs.service.fleet_state import EventWatch, is_established, vehicle_state
from gcs.service.planning import plan_job
from gcs.service.topics import valid_topic
from gcs.service.trajectories import MAX_TRAJECTORY_BYTES, OtherFleetsTrajectories, OwnRetainedTrajectories
from gcs.service.workers import jobs_topic, results_topic
from gcs.files.qgc_plan import parse_plan
from gcs.maps.zones import zones_from_fence
from gcs.flight.planning_pool import planning_pool
from gcs.service.flying import FlightDesk, pick_vehicles
from gcs.service.schema import (REPLY_TOPIC, AbortRequest, AnswerStatus, FlyRequest, PlanRequest, ReplanRequest,
                                RequestRefused, StatusRequest, UploadRequest, answer, parse_request)
from gcs.vehicles import commands, mission
from gcs.vehicles.link import MavlinkSocket, VehicleLink
from gcs.protocol.tasks import within

logger = logging.getLogger(__name__)

COMMAND_TIMEOUT_S = 15.0
UPLOAD_TIMEOUT_S = 120.0
EVENT_PERIOD_S = 0.1
_COMMANDS = {"hold": commands.hold, "land": commands.land, "return": commands.return_to_launch}


class FleetService:
    """The service: :meth:`run` until cancelled."""

    def __init__(self, cfg: ServiceConfig) -> None:
        self.cfg = cfg
        self.bus = Bus(cfg, self.on_message)
        self.topics = self.bus.topics
        self.sockets: list[MavlinkSocket] = []
        self.counters: Counter = Counter()
        self.bus.counters = self.counters
        self._watch: dict[int, EventWatch] = {}
        self._last_state: dict[int, float] = {}  # when each vehicle's state was last published (link clock)
        self._tasks: set[asyncio.Task] = set()
        self.pool = None  # the planning processes, while running
        self._flight_pool = None  # a process for flights' formations when plans go to the workers
        self.flights = FlightDesk(cfg, self.bus, self.sockets, self._answer, self.counters, self._formation_pool,
                                  lambda: self.others.current())
        self._jobs: dict[str, asyncio.Future] = {}  # plan jobs sent to the workers, by job id
        if not cfg.plan_processes:
            self.bus.subscriptions.append(results_topic(self.topics, "+"))
        self.bus.subscriptions += [self.topics.every_fleets_trajectories, self.topics.every_fleets_vehicle_status]
        self.others = OtherFleetsTrajectories(cfg.max_other_trajectories, cfg.max_other_points, self.counters)
        self.own_trajectories = OwnRetainedTrajectories()  # the plans' retained ones, cleared when over
        self.other_vehicles: dict[str, dict[int, str]] = {}      # other fleets' vehicles and their status

    def links(self) -> dict[int, VehicleLink]:
        """Every vehicle of the fleet by system id: heard with positions for a while
        (:func:`gcs.service.fleet_state.is_established`), not every system id one packet named."""
        return {sid: link for s in self.sockets for sid, link in s.vehicles.items() if is_established(link)}

    async def run(self) -> None:
        """Open the MAVLink connections and the bus; publish and answer until cancelled."""
        async with AsyncExitStack() as stack:
            for url in self.cfg.connections:
                try:
                    self.sockets.append(await stack.enter_async_context(MavlinkSocket(url)))
                except OSError as e:
                    raise GcsError(f"cannot open {url}: {e.strerror or e}") from None
            logger.info("serving fleet %r on %s; broker %s:%d", self.cfg.fleet, ", ".join(self.cfg.connections),
                        self.cfg.broker.host, self.cfg.broker.port)
            if self.cfg.plan_processes:
                self.pool = planning_pool(self.cfg.plan_processes)
            try:
                async with asyncio.TaskGroup() as tg:
                    tg.create_task(self.bus.run())
                    tg.create_task(self._publish_loop())
                    try:
                        await asyncio.Event().wait()  # until cancelled (SIGTERM, Ctrl-C)
                    finally:
                        await self.flights.end_all()  # with the bus still up: the flight's end is told
                        self.bus.stopping = True
            finally:
                for t in self._tasks:
                    t.cancel()
                for pool in (self.pool, self._flight_pool):
                    if pool is not None:
                        pool.shutdown(wait=False, cancel_futures=True)

    def _formation_pool(self):
        """The pool a flight's formation is planned in: the service's own, or one process made for flights."""
        if self.pool is not None:
            return self.pool
        if self._flight_pool is None:
            self._flight_pool = planning_pool(1)
        return self._flight_pool

    async def _publish_loop(self) -> None:
        """Events and statuses every tenth of a second; states as positions arrive (:meth:`_on_vehicle_message`)."""
        while True:
            for sid, link in self.links().items():
                if sid not in self._watch:
                    self._watch[sid] = EventWatch()
                    link.on_message(lambda msg, link=link: self._on_vehicle_message(link, msg))
                self._publish_events(sid, link)
            for topic in self.own_trajectories.due():  # a plan's trajectory that is over: off the broker
                self.bus.send(Outgoing(topic, b"", 1, True))
            await asyncio.sleep(EVENT_PERIOD_S)

    def _on_vehicle_message(self, link: VehicleLink, msg) -> None:
        """A vehicle's state as soon as a new position arrives, at most ``state_rate_hz`` times a second."""
        if msg.get_type() != "GLOBAL_POSITION_INT":
            return
        now = link.now()
        if now - self._last_state.get(link.system_id, -1e9) < 0.8 / self.cfg.state_rate_hz:  # arrival jitter
            return
        self._last_state[link.system_id] = now
        self.bus.send_state(self.topics.vehicle_state(link.system_id), json.dumps(vehicle_state(link)).encode())

    def _publish_events(self, sid: int, link: VehicleLink) -> None:
        watch = self._watch[sid]
        for ev in watch.events(link):
            if ev["kind"] == "link":
                status = b"online" if ev["connected"] else b"lost"
                logger.info("vehicle %d: %s", sid, status.decode())
                self.bus.send(Outgoing(self.topics.vehicle_status(sid), status, 1, True))
            self.bus.send(Outgoing(self.topics.vehicle_events(sid), json.dumps({"sysid": sid, **ev}).encode(), 1))

    # ----- requests ----------------------------------------------------------------------------
    def _reply_target(self, message, body_reply_to: str | None) -> tuple[tuple[str, bytes | None], str | None]:
        """Where the answers go, and why the request is refused for its reply topic (None: it is not). A reply
        topic (the MQTT 5 response topic, else ``reply_to``) must lie under the replies tree, so that a
        requester cannot make the service write where only the service may (its status, a vehicle's, another
        fleet's requests); the answer to one that does not goes to the fleet's responses topic."""
        props = getattr(message, "properties", None)
        topic = getattr(props, "ResponseTopic", None) if props is not None else None
        corr = getattr(props, "CorrelationData", None) if props is not None else None
        corr = corr if isinstance(corr, bytes) and len(corr) <= 256 else None
        tree = self.cfg.replies_topic or self.topics.replies
        for cand in (topic, body_reply_to):
            if cand is None:
                continue
            if isinstance(cand, str) and cand.startswith(tree + "/") and valid_topic(cand) \
                    and re.match(REPLY_TOPIC, cand):
                return (cand, corr), None
            return (self.topics.responses, corr), (f"reply topic {str(cand)[:80]!r} is not under {tree}/ "
                                                   f"(the only tree answers go to)")
        return (self.topics.responses, corr), None

    def _answer(self, target, request_id, status: AnswerStatus, detail: str, **extra) -> None:
        topic, corr = target
        self.bus.send(Outgoing(topic, answer(request_id, status, detail, **extra), 1, False, corr))

    def _refuse(self, target, request_id, why: str, reason: str) -> None:
        self.counters["requests_refused"] += 1
        self.counters[f"refused_{reason}"] += 1
        logger.info("request %r refused: %s", request_id, why)
        self._answer(target, request_id, AnswerStatus.ERROR, why)

    def _job_result(self, message) -> None:
        try:
            out = json.loads(message.payload)
            fut = self._jobs.get(str(out.get("job")))
        except (ValueError, AttributeError):
            self.counters["bad_plan_results"] += 1
            return
        if fut is None or fut.done():
            self.counters["duplicate_plan_results"] += 1  # a late twin of a job sent again: dropped
            return
        fut.set_result(out)

    def _other_fleet(self, message) -> None:
        """Another fleet's trajectory or vehicle status (ours are skipped; a bad one dropped and counted)."""
        parts = str(message.topic).split("/")
        fleet = parts[1]
        if fleet == self.cfg.fleet:
            return
        if parts[2] == "vehicles":
            room = len(self.other_vehicles.get(fleet, {})) < 256 and len(self.other_vehicles) < 64  # bounded
            if parts[3].isdigit() and room:
                status = bytes(message.payload[:16]).decode("ascii", "replace")
                self.other_vehicles.setdefault(fleet, {})[int(parts[3])] = status
            return
        if not message.payload:  # a trajectory cleared (its flight is over)
            self.others.drop(fleet, parts[3] if len(parts) > 3 else "")
            return
        if len(message.payload) > MAX_TRAJECTORY_BYTES:  # refused unread
            self.counters["bad_trajectories"] += 1
            return
        try:
            tr = TrajectoryMessage.model_validate_json(message.payload)
        except ValueError:
            self.counters["bad_trajectories"] += 1
            return
        if tr.fleet != fleet:
            self.counters["bad_trajectories"] += 1
            return
        self.others.put(tr)

    async def on_message(self, message) -> None:
        """One message off the bus: a request, a worker's plan result, or another fleet's news."""
        if message.topic.matches(results_topic(self.topics, "+")):
            self._job_result(message)
            return
        if message.topic.matches(self.topics.every_fleets_trajectories) or \
                message.topic.matches(self.topics.every_fleets_vehicle_status):
            self._other_fleet(message)
            return
        self.counters["requests_received"] += 1
        payload = message.payload if isinstance(message.payload, (bytes, bytearray)) else str(message.payload).encode()
        try:
            req = parse_request(bytes(payload), self.cfg.max_request_bytes)
        except RequestRefused as e:
            target, _ = self._reply_target(message, e.reply_to)
            self._refuse(target, e.request_id, str(e), "malformed")
            return
        target, why = self._reply_target(message, req.reply_to)
        if why is not None:
            self._refuse(target, req.id, why, "reply_topic")
            return
        try:
            self._act_on(target, req)
        except Exception as e:  # a bug of ours: its traceback in the log, an answer, and the service goes on
            logger.exception("request %r failed in our own code", req.id)
            self.counters["requests_internal_errors"] += 1
            self._answer(target, req.id, AnswerStatus.ERROR, f"{req.action}: internal error: {type(e).__name__}")

    def _act_on(self, target, req) -> None:
        """Act on a checked request (its answers go to ``target``)."""
        if isinstance(req, StatusRequest):
            self.counters["requests_done"] += 1
            vehicles = [vehicle_state(link) for link in self.links().values()]
            self._answer(target, req.id, AnswerStatus.RESULT, f"{len(vehicles)} vehicles", vehicles=vehicles,
                         other_fleets={f: sorted(v) for f, v in self.other_vehicles.items()},
                         other_trajectories=self.others.names(), counters=dict(self.counters),
                         commands=self.cfg.obey_commands,
                         flight=self.flights.active.request_id if self.flights.active else None)
            return
        if isinstance(req, PlanRequest):
            self._start(self._plan(target, req))
            return
        if not self.cfg.obey_commands:
            self._refuse(target, req.id, f"{req.action}: this service does not take commands (obey_commands = false)",
                         "not_allowed")
            return
        if isinstance(req, FlyRequest):
            busy = self.flights.in_progress()
            if busy is not None:  # one flight at a time: said before which vehicles are free
                self._refuse(target, req.id, busy, "not_allowed")
                return
            links = pick_vehicles(req, self.links())
            why = links if isinstance(links, str) else self.flights.start(target, req, links)
            if why is not None:
                self._refuse(target, req.id, why, "unknown_vehicle" if isinstance(links, str) else "not_allowed")
            return
        if isinstance(req, ReplanRequest):
            why = self.flights.replan(req)
            if why is not None:
                self._refuse(target, req.id, why, "not_allowed")
                return
            self.counters["requests_done"] += 1
            self._answer(target, req.id, AnswerStatus.RESULT, f"replan: handed to flight {self.flights.active.request_id}")
            return
        if isinstance(req, AbortRequest):
            got = self.flights.abort(req.flight, f"abort request {req.id}")
            if isinstance(got, str):
                self._refuse(target, req.id, got, "not_allowed")
                return
            flight, what = got
            self._answer(target, req.id, AnswerStatus.ACCEPTED, f"abort flight {flight.request_id}: {what}")
            self._start(self._aborted(target, req, flight))
            return
        link = self.links().get(req.vehicle)
        if link is None:
            self._refuse(target, req.id, f"{req.action}: no vehicle {req.vehicle} (heard {sorted(self.links())})",
                         "unknown_vehicle")
            return
        busy = self.flights.busy_with(req.vehicle)
        if isinstance(req, UploadRequest) and busy is not None:
            self._refuse(target, req.id, f"upload: vehicle {req.vehicle} is flying flight {busy}", "not_allowed")
            return
        self._answer(target, req.id, AnswerStatus.ACCEPTED, f"{req.action} vehicle {req.vehicle}")
        self._start(self._command(target, req, link))

    def _start(self, coro) -> None:
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _plan(self, target, req: PlanRequest) -> None:
        """Plan in a worker process: the event loop (and the vehicles' streams) never waits on it."""
        self._answer(target, req.id, AnswerStatus.ACCEPTED, f"planning on {req.scenario}")
        loop = asyncio.get_running_loop()
        try:
            work = (loop.run_in_executor(self.pool, plan_job, req.model_dump()) if self.pool is not None
                    else self._plan_on_workers(req))
            out = await within(work, self.cfg.plan_timeout_s)
        except TimeoutError:
            out = {"error": f"not planned within {self.cfg.plan_timeout_s:g} s"}
        except Exception as e:  # a broken worker process: logged with its traceback, answered, never fatal
            logger.exception("plan %s failed in its worker", req.id)
            out = {"error": f"the planning process failed: {type(e).__name__}"}
        if "error" in out:
            self.counters["requests_failed"] += 1
            self._answer(target, req.id, AnswerStatus.ERROR, f"plan: {out['error']}")
            return
        self._keep_clear(target, req, out)

    def _keep_clear(self, target, req: PlanRequest, out: dict) -> None:
        """Time the plan, delay it until it keeps clear of every other fleet's trajectory (or refuse it,
        saying where and when), publish it for the others, answer."""
        import time

        import numpy as np

        from gcs.protocol.geo import EnuFrame, GeoPoint

        start = req.start_at_unix_s or time.time()
        t, lla = timed_track(np.asarray(out["points_enu_m"]), EnuFrame(GeoPoint(*self.cfg.grid_origin)), start,
                             self.cfg.cruise_mps)
        delay, conflict = least_delay([(t, lla)], self.others.current(), self.cfg.safe_distance_m,
                                      self.cfg.max_delay_s)
        if delay is None:
            self.counters["plans_in_conflict"] += 1
            self._answer(target, req.id, AnswerStatus.ERROR, f"plan: would come within {conflict.describe()} (safe "
                         f"distance {self.cfg.safe_distance_m:g} m; no delay up to {self.cfg.max_delay_s:g} s clears it)")
            return
        t = t + delay
        msg = TrajectoryMessage(fleet=self.cfg.fleet, id=req.id, t_unix_s=[round(float(v), 3) for v in t],
                                lla=[(round(float(a), 7), round(float(b), 7), round(float(c), 2)) for a, b, c in lla])
        self.bus.send(Outgoing(self.topics.trajectory(req.id), msg.model_dump_json().encode(), 1, True))
        self.own_trajectories.published(self.topics.trajectory(req.id), float(t[-1]))
        self.counters["requests_done"] += 1
        note = f", delayed {delay:.0f} s to keep clear of the other fleets" if delay else ""
        self._answer(target, req.id, AnswerStatus.RESULT, f"planned {out['length_m']:.0f} m in {out['plan_s']:.2f} s{note}",
                     plan=out, start_at_unix_s=round(float(t[0]), 3), delay_s=delay)

    async def _plan_on_workers(self, req: PlanRequest) -> dict:
        """Send the job to the workers' shared subscription, again every ``plan_retry_s`` until a result."""
        job_id = f"{req.id}-{uuid.uuid4().hex[:8]}"
        fut = asyncio.get_running_loop().create_future()
        self._jobs[job_id] = fut
        job = json.dumps({"job": job_id, "request": req.model_dump()}).encode()
        try:
            while True:
                self.bus.send(Outgoing(jobs_topic(self.topics), job, 1))
                try:
                    return await within(asyncio.shield(fut), self.cfg.plan_retry_s)
                except TimeoutError:
                    self.counters["plan_jobs_sent_again"] += 1
                    logger.info("plan job %s: no result in %.0f s, sent again", job_id, self.cfg.plan_retry_s)
        finally:
            self._jobs.pop(job_id, None)

    async def _aborted(self, target, req: AbortRequest, flight) -> None:
        """The abort's result once the flight's safe end is done (its own answers say how each vehicle ended);
        the safe end's waits follow the vehicles, so this waits for it."""
        await asyncio.wait([flight.task])
        self.counters["requests_done"] += 1
        ends = "; ".join(f"vehicle {sid}: {s}" for sid, s in zip(flight.sysids, flight.log.end_states)) \
            if flight.log is not None and flight.log.end_states else "before take-off, nothing was armed"
        self._answer(target, req.id, AnswerStatus.RESULT, f"abort: flight {flight.request_id} ended: {ends}")

    async def _command(self, target, req, link: VehicleLink) -> None:
        """A vehicle command or a plan upload; its result or the vehicle's refusal answered."""
        lines: list[str] = []
        try:
            if isinstance(req, UploadRequest):
                plan = parse_plan(json.dumps(req.plan), "upload: plan")
                lines = await within(mission.upload_lists(link, plan.mission, plan.fence, plan.rally),
                                     UPLOAD_TIMEOUT_S)
                self.flights.uploaded_fences[req.vehicle] = zones_from_fence(plan.fence, "upload: plan")  # for the map
            else:
                await within(_COMMANDS[req.action](link), COMMAND_TIMEOUT_S)
        except (GcsError, TimeoutError) as e:
            self.counters["requests_failed"] += 1
            self._answer(target, req.id, AnswerStatus.ERROR, f"{req.action} vehicle {req.vehicle}: {e or 'timed out'}")
            return
        self.counters["requests_done"] += 1
        logger.info("request %s: %s vehicle %d done", req.id, req.action, req.vehicle)
        self._answer(target, req.id, AnswerStatus.RESULT, "; ".join(lines) or f"{req.action} vehicle {req.vehicle}: done")


async def serve(cfg: ServiceConfig) -> None:
    """Run the service until cancelled (the CLI cancels it on SIGTERM and Ctrl-C)."""
    await FleetService(cfg).run()

