"""The simulator's clock is PX4 SITL's lockstep clock: it advances with the physics, so a stalled
machine slows it (its vehicles' time_boot_ms say so) and no motion is ever skipped or burst through."""

import asyncio
import socket
import time

from gcs.protocol.framing import encode, new_parser
from gcs.protocol.px4 import GCS_COMPONENT_ID, GCS_SYSTEM_ID, TypeMask
from gcs.protocol.px4 import MAVLINK as M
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


def _setpoints(port: int, count: int) -> None:
    """``count`` position setpoints, x = 0 .. count - 1, sent at once to a vehicle's GCS port from a plain
    socket (while the caller holds the event loop: every one waits in the vehicle's socket)."""
    mav = new_parser(GCS_SYSTEM_ID, GCS_COMPONENT_ID)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for i in range(count):
            msg = mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, TypeMask.POSITION,
                                                           float(i), 0.0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0)
            s.sendto(encode(mav, msg), ("127.0.0.1", port))


async def test_setpoints_that_queued_while_the_simulator_stalled_are_all_read_at_its_next_tick():
    # A starved simulator (niced beside a CPU-bound process) ticks late, once per event-loop pass; asyncio's own
    # datagram transport reads one datagram a pass, so at 0.6x its 25 Hz ticks fell behind 21 packets a second
    # and its vehicle flew setpoints seconds old (test_map_flight beside stress-ng, 45.3 m off its track).
    cfg = SimConfig((DEFAULT_HOME,), (VehiclePorts(0, free_udp_port(), None, None),), speed=1000.0, preflight_s=0.2)
    async with Simulator(cfg) as sim:
        vehicle = sim.vehicles[0]
        _setpoints(vehicle.local_port("gcs"), 100)
        ticks, deadline = sim.ticks, time.monotonic() + 5.0
        while vehicle.ap.setpoint is None or vehicle.ap.setpoint.position_ned_m[0] != 99.0:
            assert time.monotonic() < deadline, f"newest setpoint not flown: {vehicle.ap.setpoint}"
            await asyncio.sleep(0)
        # the ticks are late (1000x): one an event-loop pass; a pass reads for READ_BUDGET_S (about 50 setpoints
        # here, 4 ticks quiet), asyncio's own transport one datagram (100 ticks)
        assert sim.ticks - ticks <= 20
        assert vehicle.links["gcs"].counters.rx_packets == 100
