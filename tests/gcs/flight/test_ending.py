"""The safe end's wait for a vehicle it cannot hear (gcs.flight.ending), on the built-in simulator over real
UDP: the wait is the vehicles' time, so a cut that outlasts the nominal wall time on a machine that runs the
vehicles slower than asked is still waited out, and the vehicle is brought down when it is heard again."""

import asyncio

from gcs.flight.ending import safe_end
from gcs.flight.log import FlightLog
from gcs.flight.options import AbortAction
from gcs.vehicles import commands
from gcs.vehicles.link import MavlinkSocket
from sim.server import Simulator
from tests.gcs.conftest import shared_port_config
from tests.sim.conftest import free_udp_port

SIM_SPEED, TOLD_SCALE = 4.0, 12.0  # the vehicles run at a third of the scale the ground station was told
CUT_S, LOST_WAIT_S = 40.0, 60.0     # the vehicles' seconds; the old wall-time wait was 60 / 12 = 5 s


async def test_a_lost_vehicle_is_waited_for_on_the_vehicles_clock_and_brought_down_when_heard_again():
    port = free_udp_port()
    async with Simulator(shared_port_config(2, port, speed=SIM_SPEED)) as sim, \
            MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(2, timeout_s=10)
        for l in links:
            await commands.wait_ready(l, 10.0)
            await commands.arm(l)
            await commands.takeoff(l, 8.0)
        for l in links:
            await commands.wait_in_air(l, 20.0)
        sim.set_faults(1, "gcs", cut=1)
        cut_at = sim.now()

        async def come_back():  # the radio back in range CUT_S of the vehicles' time later (10 s of wall time)
            while sim.now() < cut_at + CUT_S:
                await asyncio.sleep(0.05)
            sim.set_faults(1, "gcs", cut=0)

        log = FlightLog(["leader", "follower 1"])
        back = asyncio.create_task(come_back())
        async def found_lost():  # after 3 s of wall time: the safe end starts with it lost, 7 s before it is back
            while links[1].connected:
                await asyncio.sleep(0.05)
        await asyncio.wait_for(found_lost(), 10.0)
        await asyncio.wait_for(safe_end(links, AbortAction.LAND, log, hold_first=True, time_scale=TOLD_SCALE,
                                        lost_wait_s=LOST_WAIT_S), 90)
        await back
    assert log.end_states == ["landed and disarmed", "landed and disarmed"], (log.end_states, log.events)
    assert "vehicle 2: heard again" in log.events
    assert sim.now() - cut_at >= CUT_S and not any(v.ap.armed for v in sim.vehicles)
