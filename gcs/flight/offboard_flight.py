"""A formation flown offboard: one setpoint stream for every vehicle, the transfer chained to the
formation trajectories so that all leave and arrive in step; the transfer spreads the vehicles out
(:mod:`gcs.flight.spread`) before they fly side by side."""

from __future__ import annotations

import asyncio
import logging

import numpy as np

from gcs.errors import GcsError
from gcs.flight.errors import FlightAborted
from gcs.flight.events import LostPolicy
from gcs.flight.plan_clock import BRAKE_S, HeldClock, LoopGaps, heading_to
from gcs.flight.planning_pool import planning_pool
from gcs.flight.replanner import InFlightReplanner
from gcs.flight.frames import trajectory_to_vehicle_ned
from gcs.flight.spread import NEAR_GROUND_M, SAFE_MARGIN_M, PlannedSpread, plan_transfers, settled_legs, spread_trajectories
from gcs.flight.transfer import chain_trajectories
from gcs.flight.watch import check_sample, flown_enu, flown_velocity_enu
from gcs.vehicles.clock import VehicleClock
from gcs.vehicles.offboard import Follow, OffboardStreamer, start_offboard
from planner.metrics import closest_pair

logger = logging.getLogger(__name__)


def hover_points(links, frames, grid_frame) -> np.ndarray:
    """``(n, 3)`` where each vehicle hovers now (grid ENU), where its transfer begins."""
    ups = flown_enu(links, frames, grid_frame)
    if ups is None:
        raise FlightAborted("a vehicle reports no local position")
    return ups


async def fly_offboard(links, frames, plan, grid_frame, opts, log, say, events=(), inbox=None, on_tracks=None,
                       pool=None, spread: PlannedSpread | None = None) -> None:
    """Stream every vehicle's transfer then its part of the formation, in step; watch every sample; act on
    ``events``, on those put in ``inbox`` while it flies, and (re-forming) on a lost follower, by replanning
    in flight (:mod:`gcs.flight.replanner`). ``on_tracks(tracks_enu_m (n, T, 3), t0_monotonic_s, step_wall_s)``
    is told the formation's tracks (grid ENU) when its phase begins and after every replan. Replans run in
    ``pool`` (a process pool of the caller's), or in a worker process of the flight's own when needed. The
    spread-out is the preflight's ``spread`` when the vehicles hover where it planned them
    (:func:`gcs.flight.spread.settled_legs`), else searched again from where they hover."""
    hovers = hover_points(links, frames, grid_frame)
    legs = settled_legs(spread, hovers) if spread is not None else None
    if legs is not None:
        planned_legs = spread.legs
        logger.info("the vehicles hover within %.1f m of where the preflight planned the spread-out from: "
                    "flying its legs", float(np.linalg.norm(hovers - spread.ups_enu, axis=1).max()))
    else:
        # the timed search takes seconds for tens of vehicles: off the event loop, which keeps the links
        legs = planned_legs = await asyncio.to_thread(plan_transfers, plan, hovers)
    transfers = spread_trajectories(legs)
    how = "one after another as their ways clear" if any(l[0].t0_s > 0 for l in planned_legs) else "all together"
    low = sum(l[0].low for l in planned_legs)
    if low:
        how += f", {low} of {len(legs)} crossing low to under their starts"
    full = [chain_trajectories(trajectory_to_vehicle_ned(a, grid_frame, f), trajectory_to_vehicle_ned(b, grid_frame, f))
            for a, b, f in zip(transfers, plan.trajectories, frames)]
    transfer_s = transfers[0].duration_s
    formation_t0 = full[0].t_s[len(transfers[0].t_s)]
    bound_m = opts.tracking_bound_m(plan.grid.cell_m)
    own = pool is None and bool(events or inbox is not None or opts.on_lost is LostPolicy.REFORM)
    pool = planning_pool(1) if own else pool
    replanner = InFlightReplanner(links, frames, plan, grid_frame, opts, log, say, pool, events, formation_t0, inbox,
                                  on_tracks)
    vehicle_clock = VehicleClock(links, opts.time_scale)
    clock = HeldClock(vehicle_clock.now)  # the spread-out waits for the vehicles (gcs.flight.plan_clock)
    spacing_m = plan.params.safe_distance_cells * plan.grid.cell_m + SAFE_MARGIN_M
    try:
        async with OffboardStreamer(rate_hz=opts.rate_hz, clock=clock.now, pace=lambda: clock.rate) as streamer:
            say("streaming, switching to offboard")
            try:
                async with asyncio.TaskGroup() as tg:  # one refusing cancels the others' retries (the safe end follows)
                    for l in links:
                        tg.create_task(start_offboard(streamer, l))
            except* GcsError as eg:
                raise eg.exceptions[0] from None
            t0 = clock.now()
            replanner.start([Follow(tr, t0, opts.time_scale) for tr in full], streamer)
            say(f"spreading out to the starts ({transfer_s:.0f} s, {how}), "
                f"then the formation ({plan.trajectories[0].duration_s:.0f} s)")
            every = max(1, int(round(1.0 / float(np.median(np.diff(plan.trajectories[0].t_s))))))

            def tell_tracks(formation_wall_s: float) -> None:  # one sample a second of the vehicles' time
                if on_tracks is not None:
                    on_tracks(np.stack([tr.position_enu_m[::every] for tr in plan.trajectories]), formation_wall_s,
                              float(plan.trajectories[0].t_s[every]) / opts.time_scale)
            tell_tracks(t0 + formation_t0 / opts.time_scale)
            last_report, formation_started = -1, False
            period_s = 0.2 / max(1.0, opts.time_scale ** 0.5)
            gaps = LoopGaps(period_s)
            while not replanner.finished(clock.now()):
                await asyncio.sleep(period_s)
                gap_s = gaps.tick()
                streamer.check()
                now = clock.now()
                tp = (now - t0) * opts.time_scale
                replanner.step(now)
                flown = flown_enu(links, frames, grid_frame)
                if flown is None:
                    continue
                ages = _position_ages(links, vehicle_clock)
                planned = replanner.planned_enu(now - ages)  # where each was to be when it measured its position
                in_form = tp >= formation_t0
                on = replanner.active
                if not in_form:
                    run_on_s = (ages + gap_s) * opts.time_scale + BRAKE_S
                    heading = heading_to(flown, flown_velocity_enu(links), run_on_s)
                    # low: seen, headed and planned within NEAR_GROUND_M of its home (a vehicle climbing
                    # into one above is planned high: that pair is held for as before)
                    low = np.max([flown[:, 2], heading[:, 2], planned[:, 2]], axis=0) - log.homes_z_m <= NEAR_GROUND_M
                    clock.guard(flown[on], planned[on], spacing_m, vehicle_clock.vehicle_elapsed_s(),
                                [log.names[k] for k in on], heading[on], low[on])
                elif not formation_started:
                    formation_started = True
                    if clock.held_s > 0.5:  # the formation began later than first said
                        tell_tracks(now - (tp - formation_t0) / opts.time_scale)
                log.record(tp - formation_t0, flown, planned, in_form)
                why = check_sample([links[k] for k in on], flown[on], planned[on], opts, in_form, True,
                                   log.homes_z_m[on], bound_m)
                if why is not None:
                    raise FlightAborted(why)
                pct = int(100 * min(1.0, (now - t0) / max(replanner.end_wall_s() - t0, 1e-9)))
                if pct // 10 != last_report:
                    last_report = pct // 10
                    say(f"{pct:3d} % of the flight, plan time {tp:5.0f} s{_now_line(flown[on], planned[on], in_form)}")
            # the trajectory ended at the goal: hold there in offboard a moment, then land
            await asyncio.sleep(1.0 / opts.time_scale)
    finally:
        await replanner.close()
        log.time_scale = vehicle_clock.measured_scale()
        if clock.held_s > 0.5:
            log.events.append(f"the spread-out waited {clock.held_s * opts.time_scale:.0f} s of the vehicles' time "
                              f"for vehicles to be seen where the next step needs them")
        if own:
            pool.shutdown(wait=False, cancel_futures=True)


def _position_ages(links, clock: VehicleClock) -> np.ndarray:
    """``(n,)`` how long ago (wall-like seconds of ``clock``, >= 0) each vehicle measured its latest local
    position, by its own ``time_boot_ms``: a position is compared with where its setpoint was then, whether
    it came late over the link or sat in the ground station's socket while the machine was busy (a link
    that goes quiet is the lost-link watch's, not a tracking error). By its arrival when it has no time.
    An age, not a moment: the plan's clock is the vehicles' less the spread-out's holds."""
    now = clock.now()
    out = []
    for l in links:
        t = l.telemetry
        at = clock.at_vehicle_time(l, t.local_boot_s)
        if at is None:
            age = max(0.0, l.now() - t.local_t_s) if t.local_t_s is not None else 0.0
        else:
            age = max(0.0, now - at)
        out.append(age)
    return np.array(out)


def _now_line(flown: np.ndarray, planned: np.ndarray, in_formation: bool) -> str:
    """The closest two vehicles and, in formation, the worst tracking now, for a progress line."""
    text = ""
    if len(flown) > 1:
        text += f", closest two {closest_pair(flown)[0]:.0f} m apart"
    if in_formation:
        text += f", worst tracking {np.linalg.norm(flown - planned, axis=1).max():.1f} m"
    return text
