"""A formation flown offboard: one setpoint stream for every vehicle, the transfer chained to the
formation trajectories so that all leave and arrive in step; the transfer spreads the vehicles out
(:mod:`gcs.flight.spread`) before they fly side by side."""

from __future__ import annotations

import asyncio
import time

import numpy as np

from gcs.flight.errors import FlightAborted
from gcs.flight.events import LostPolicy
from gcs.flight.planning_pool import planning_pool
from gcs.flight.replanner import InFlightReplanner
from gcs.flight.frames import trajectory_to_vehicle_ned
from gcs.flight.spread import plan_transfers, spread_trajectories
from gcs.flight.transfer import chain_trajectories
from gcs.flight.watch import check_sample, flown_enu
from gcs.vehicles.offboard import Follow, OffboardStreamer, start_offboard
from planner.metrics import pairwise_distances


def transfers_from_here(links, frames, plan, grid_frame):
    """Each vehicle's spread transfer (grid ENU, one clock) from where it hovers now to its start."""
    ups = flown_enu(links, frames, grid_frame)
    if ups is None:
        raise FlightAborted("a vehicle reports no local position")
    return plan_transfers(plan, ups)


async def fly_offboard(links, frames, plan, grid_frame, opts, log, say, events=(), inbox=None, on_tracks=None,
                       pool=None) -> None:
    """Stream every vehicle's transfer then its part of the formation, in step; watch every sample; act on
    ``events``, on those put in ``inbox`` while it flies, and (re-forming) on a lost follower, by replanning
    in flight (:mod:`gcs.flight.replanner`). ``on_tracks(tracks_enu_m (n, T, 3), t0_monotonic_s, step_wall_s)``
    is told the formation's tracks (grid ENU) when its phase begins and after every replan. Replans run in
    ``pool`` (a process pool of the caller's), or in a worker process of the flight's own when needed."""
    legs = transfers_from_here(links, frames, plan, grid_frame)
    transfers = spread_trajectories(legs)
    how = "one after another to staggered heights" if any(l[0].t0_s > 0 for l in legs) else "all together"
    full = [chain_trajectories(trajectory_to_vehicle_ned(a, grid_frame, f), trajectory_to_vehicle_ned(b, grid_frame, f))
            for a, b, f in zip(transfers, plan.trajectories, frames)]
    transfer_s = transfers[0].duration_s
    formation_t0 = full[0].t_s[len(transfers[0].t_s)]
    bound_m = opts.tracking_bound_m(plan.grid.cell_m)
    own = pool is None and bool(events or inbox is not None or opts.on_lost is LostPolicy.REFORM)
    pool = planning_pool(1) if own else pool
    replanner = InFlightReplanner(links, frames, plan, grid_frame, opts, log, say, pool, events, formation_t0, inbox,
                                  on_tracks)
    try:
        async with OffboardStreamer(rate_hz=opts.rate_hz) as streamer:
            say("streaming, switching to offboard")
            await asyncio.gather(*(start_offboard(streamer, l) for l in links))
            t0 = time.monotonic()
            replanner.start([Follow(tr, t0, opts.time_scale) for tr in full], streamer)
            say(f"spreading out to the starts ({transfer_s:.0f} s, {how}), "
                f"then the formation ({plan.trajectories[0].duration_s:.0f} s)")
            if on_tracks is not None:  # one sample a second of the vehicles' time
                every = max(1, int(round(1.0 / float(np.median(np.diff(plan.trajectories[0].t_s))))))
                on_tracks(np.stack([tr.position_enu_m[::every] for tr in plan.trajectories]),
                          t0 + formation_t0 / opts.time_scale, float(plan.trajectories[0].t_s[every]) / opts.time_scale)
            last_report = -1
            while not replanner.finished(time.monotonic()):
                await asyncio.sleep(0.2 / max(1.0, opts.time_scale ** 0.5))
                now = time.monotonic()
                tp = (now - t0) * opts.time_scale
                replanner.step(now)
                flown = flown_enu(links, frames, grid_frame)
                if flown is None:
                    continue
                planned = replanner.planned_enu(now)
                in_form = tp >= formation_t0
                log.record(tp - formation_t0, flown, planned, in_form)
                on = replanner.active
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
        if own:
            pool.shutdown(wait=False, cancel_futures=True)


def _now_line(flown: np.ndarray, planned: np.ndarray, in_formation: bool) -> str:
    """The closest two vehicles and, in formation, the worst tracking now, for a progress line."""
    text = ""
    if len(flown) > 1:
        d = pairwise_distances(flown)
        np.fill_diagonal(d, np.inf)
        text += f", closest two {d.min():.0f} m apart"
    if in_formation:
        text += f", worst tracking {np.linalg.norm(flown - planned, axis=1).max():.1f} m"
    return text
