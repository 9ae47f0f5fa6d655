"""The simulator's clock is PX4 SITL's lockstep clock: it advances with the physics, so a stalled
machine slows it (its vehicles' time_boot_ms say so) and no motion is ever skipped or burst through."""

import asyncio
import time

from gcs.vehicles.link import MavlinkSocket
from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts
from tests.sim.conftest import free_udp_port


async def test_a_stalled_loop_slows_the_clock_instead_of_skipping_motion():
    port = free_udp_port()
    cfg = SimConfig((DEFAULT_HOME,), (VehiclePorts(0, port, None, None),), speed=4.0, preflight_s=0.2)
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        link = (await sock.wait_vehicles(1, timeout_s=10))[0]
        await asyncio.sleep(0.5)
        before, ticks = sim.now(), sim.ticks
        time.sleep(1.0)  # the whole process stalls (a busy machine), 4 s of simulated time at 4x
        await asyncio.sleep(0.1)
        assert sim.now() - before < 1.5  # not caught up in one burst: the 4 s are not made up at all
        assert abs(sim.now() - sim.ticks / cfg.physics_hz) < 1e-9  # the clock is the ticks
        wall0, sim0 = time.monotonic(), sim.now()
        await asyncio.sleep(2.0)
        rate = (sim.now() - sim0) / (time.monotonic() - wall0)
        assert 2.0 < rate < 4.2  # back at its pace (a loaded machine gives less, never more)
        await link.wait_until(lambda t: t.boot_s is not None and t.boot_s >= sim.now() - 0.5, 5.0, "a fresh position")
        assert abs(link.telemetry.boot_s - sim.now()) < 0.6  # what the vehicle tells is its clock
        assert sim.ticks > ticks
