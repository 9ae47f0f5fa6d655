"""Offboard streaming against the simulator: stream first, then OFFBOARD; a timed trajectory in the vehicle's frame."""

import asyncio
import time

import numpy as np
import pytest

from gcs.vehicles import commands
from gcs.errors import GcsError
from gcs.protocol.geo import EnuFrame, GeoPoint, NedFrame
from gcs.flight.frames import trajectory_to_vehicle_ned
from gcs.vehicles.offboard import Follow, Hold, OffboardStreamer, jitter_ms, start_offboard
from gcs.protocol.px4 import FlightMode
from planner.trajectory import Trajectory

SPEED = 4.0  # the simulator's speed factor in the fixture


def _line_trajectory(grid: EnuFrame, home: GeoPoint, length_m=24.0, alt_m=8.0, speed_mps=3.0,
                     accel_mps2=1.5) -> Trajectory:
    """Straight north from above home, trapezoidal speed profile, in the grid's ENU frame."""
    start = grid.from_geodetic([home.lat_deg, home.lon_deg, home.alt_amsl_m + alt_m])
    ramp_s = speed_mps / accel_mps2
    cruise_s = (length_m - speed_mps * ramp_s) / speed_mps
    total = 2 * ramp_s + cruise_s
    t = np.arange(0.0, total + 1e-9, 0.05)
    v = np.minimum.reduce([accel_mps2 * t, np.full_like(t, speed_mps), accel_mps2 * (total - t)]).clip(0)
    d = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * np.diff(t))])
    return Trajectory(t, start + np.outer(d, [0.0, 1.0, 0.0]), np.outer(v, [0.0, 1.0, 0.0]))


async def test_stream_then_offboard_then_follow_a_timed_trajectory(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    home = link.telemetry.home
    # the planner's grid has its own origin, 300 m south-west of home and 40 m lower
    grid = EnuFrame(GeoPoint(*map(float, NedFrame(home).to_geodetic([-300.0, -300.0, 40.0]))))
    traj = _line_trajectory(grid, home)
    ned = trajectory_to_vehicle_ned(traj, grid, link.telemetry.local_origin)
    # 8 m above home, in the vehicle's frame (about its EKF origin, which is not home)
    home_ned = NedFrame(link.telemetry.local_origin).from_geodetic([home.lat_deg, home.lon_deg, home.alt_amsl_m])
    assert np.allclose(ned.position_ned_m[0], home_ned + [0, 0, -8.0], atol=1e-3)
    await commands.arm(link)
    await commands.takeoff(link, 8.0)
    await link.wait_until(lambda t: t.alt_rel_m is not None and t.alt_rel_m > 7.5, 20.0, "at 8 m")
    async with OffboardStreamer(rate_hz=20.0, keep_times=True) as streamer:
        await start_offboard(streamer, link, Hold(ned.position_ned_m[0]))
        assert link.telemetry.mode is FlightMode.OFFBOARD or sim.vehicles[0].ap.mode is FlightMode.OFFBOARD
        follow = Follow(ned, time.monotonic(), time_scale=SPEED)
        streamer.set_source(link, follow)
        errors = []
        while not follow.finished(time.monotonic()):
            await link.wait_for("LOCAL_POSITION_NED", timeout_s=1.0)
            want, _ = ned.sample(follow.plan_time_s(time.monotonic()))
            errors.append(float(np.linalg.norm(np.asarray(link.telemetry.local_ned_m) - want)))
        await asyncio.sleep(1.0)
        end = np.asarray(link.telemetry.local_ned_m)
    assert np.linalg.norm(end - ned.position_ned_m[-1]) < 0.5
    # velocity feed-forward keeps the vehicle on the timed trajectory, not behind it
    assert np.percentile(errors, 90) < 1.5, np.percentile(errors, 90)
    period = 1 / 20.0
    j = jitter_ms(streamer.send_times_s[1], period)
    rate = (len(streamer.send_times_s[1]) - 1) / (streamer.send_times_s[1][-1] - streamer.send_times_s[1][0])
    assert rate >= 19.5 and np.percentile(j, 50) < 5.0
    # the stream stopped cleanly: the vehicle's offboard-loss failsafe returns it home
    await link.wait_until(lambda t: t.mode is FlightMode.RETURN, 3.0, "returning after the stream stopped")
    assert streamer._task is None


async def test_offboard_refused_without_stream_and_bad_rate(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    with pytest.raises(GcsError, match="rate must be > 0"):
        OffboardStreamer(rate_hz=0)
    await commands.arm(link)
    await commands.takeoff(link, 5.0)
    await commands.wait_in_air(link)
    async with OffboardStreamer() as streamer:
        await start_offboard(streamer, link)  # holds where it is
        await link.wait_until(lambda t: t.mode is FlightMode.OFFBOARD, 2.0, "offboard")
        await commands.hold(link)
    assert sim.vehicles[0].ap.mode is FlightMode.HOLD


async def test_a_stream_that_dies_is_seen_at_the_next_check_with_its_own_error():
    class Broken:
        def at(self, now_s):
            raise ZeroDivisionError("a source's bug")

    class Link:  # what the streamer reads of a link before it sends
        system_id = 7

    s = OffboardStreamer(rate_hz=50.0)
    async with s:
        s.check()  # alive
        s.set_source(Link(), Broken())
        await asyncio.sleep(0.1)
        with pytest.raises(ZeroDivisionError, match="a source's bug"):
            s.check()
    # seen once: stopping it does not raise the same error a second time


async def test_while_streams_run_the_objects_alive_when_the_first_began_are_out_of_the_collectors_sight():
    """gc.freeze for the objects a stream's flight holds (its plan: a full collection of a hundred vehicles'
    held the loop 132 ms); still frozen while a second stream runs, handed back when the last one ends, on
    every way out (here a stop after an explicit stop, and an exception)."""
    import gc

    from gcs.vehicles.offboard import OffboardStreamer

    assert gc.get_freeze_count() == 0
    plan_like = [[k] for k in range(1000)]  # alive before the streams
    async with OffboardStreamer(rate_hz=20) as first:
        assert gc.get_freeze_count() >= len(plan_like)
        try:
            async with OffboardStreamer(rate_hz=20):
                raise RuntimeError("a flight's own error")
        except RuntimeError:
            pass
        assert gc.get_freeze_count() >= len(plan_like)  # the first stream still runs: still frozen
        await first.stop()
    assert gc.get_freeze_count() == 0
