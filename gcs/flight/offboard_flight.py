"""A formation flown offboard: one setpoint stream for every vehicle, the transfer chained to the
formation trajectories so that all leave and arrive in step."""

from __future__ import annotations

import asyncio
import time

import numpy as np

from gcs.flight.errors import FlightAborted
from gcs.flight.transfer import chain_trajectories, transfer_duration_s, transfer_trajectory
from gcs.flight.watch import check_sample, flown_enu
from gcs.protocol.geo import ned_to_enu
from gcs.vehicles.offboard import Follow, OffboardStreamer, start_offboard

async def fly_offboard(links, frames, trajs_ned, plan, grid_frame, opts, log, say) -> None:
    starts = [np.asarray(l.telemetry.local_ned_m, dtype=float) for l in links]
    transfer_s = max(transfer_duration_s(s, tr.position_ned_m[0]) for s, tr in zip(starts, trajs_ned))
    full = [chain_trajectories(transfer_trajectory(s, tr.position_ned_m[0], duration_s=transfer_s), tr)
            for s, tr in zip(starts, trajs_ned)]
    formation_t0 = full[0].t_s[len(full[0].t_s) - len(trajs_ned[0].t_s)]
    async with OffboardStreamer(rate_hz=opts.rate_hz) as streamer:
        say("streaming, switching to offboard")
        await asyncio.gather(*(start_offboard(streamer, l) for l in links))
        t0 = time.monotonic()
        follows = [Follow(tr, t0, opts.time_scale) for tr in full]
        for l, f in zip(links, follows):
            streamer.set_source(l, f)
        say(f"flying to the start ({transfer_s:.0f} s), then the formation ({plan.trajectories[0].duration_s:.0f} s)")
        last_report = -1
        while not all(f.finished(time.monotonic()) for f in follows):
            await asyncio.sleep(0.2 / max(1.0, opts.time_scale ** 0.5))
            now = time.monotonic()
            tp = follows[0].plan_time_s(now)
            flown = flown_enu(links, frames, grid_frame)
            if flown is None:
                continue
            planned = np.array([ned_to_enu(grid_frame, fr, f.at(now)[0]) for fr, f in zip(frames, follows)])
            in_form = tp >= formation_t0
            log.record(tp - formation_t0, flown, planned, in_form)
            why = check_sample(links, flown, planned, opts, in_form, offboard=True)
            if why is not None:
                raise FlightAborted(why)
            pct = int(100 * tp / full[0].t_s[-1])
            if pct // 10 != last_report:
                last_report = pct // 10
                say(f"{pct:3d} % of the flight, plan time {tp:5.0f} s")
        # the trajectory ended at the goal: hold there in offboard a moment, then land
        await asyncio.sleep(1.0 / opts.time_scale)
