"""Nothing cancels the safe end but the vehicles being down (gcs.flight.stop): a flight on the built-in
simulator, cancelled again and again while it comes down, returns only when every vehicle is landed
and disarmed; an operator's third signal in quick succession leaves them, told once more to land."""

import asyncio
from contextlib import asynccontextmanager

import pytest

from gcs.flight.fly import fly_formation
from gcs.flight.log import FlightLog
from gcs.flight.options import AbortAction, FlightOptions
from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start
from gcs.flight.stop import FlightStop
from gcs.jobs.flights import plan_case
from gcs.protocol.geo import EnuFrame
from gcs.protocol.px4 import FlightMode, LandedState
from gcs.vehicles.link import MavlinkSocket
from sim.server import SimConfig, Simulator, VehiclePorts
from tests.sim.conftest import FAST_DESCENT, free_udp_port

SHORT_GOAL = (48, 40, 26)
SPEED = 10.0


@asynccontextmanager
async def _flight_in_offboard():
    """(simulator, links, log, what the stop said, the stop, the flight's task) of three vehicles flying a short
    Case 2 in offboard."""
    plan = plan_case("case2", SHORT_GOAL, hold_level=False)
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    port = free_udp_port()
    cfg = SimConfig(homes, tuple(VehiclePorts(0, port, None, None) for _ in homes), speed=SPEED, preflight_s=0.5,
                    params=FAST_DESCENT)
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(3, timeout_s=10)
        log, said = FlightLog(plan.vehicle_names), []
        stop = FlightStop(said.append)
        task = asyncio.create_task(fly_formation(links, plan, EnuFrame(DEFAULT_ORIGIN),
                                                 FlightOptions(time_scale=SPEED, rate_hz=40.0, safe_distance_m=30.0),
                                                 log=log, stop=stop))
        try:
            await links[0].wait_until(lambda t: t.mode is FlightMode.OFFBOARD, 60.0, "offboard")
            await asyncio.sleep(1.0)
            yield sim, links, log, said, stop, task
        finally:
            if not task.done():
                task.cancel()
                await asyncio.wait([task], timeout=120)


def _down(sim) -> bool:
    return all(not v.ap.armed and v.ap.landed_state is LandedState.ON_GROUND for v in sim.vehicles)


async def test_cancels_during_the_safe_end_wait_for_every_vehicle_down():
    async with _flight_in_offboard() as (sim, links, log, said, stop, task):
        stop.ask("SIGTERM", operator_signal=True)
        await links[0].wait_until(lambda t: t.mode in (FlightMode.HOLD, FlightMode.LAND), 20.0, "holding")
        for _ in range(5):  # a second signal, a second abort, asyncio.run's own cancels: none ends it
            task.cancel()
            await asyncio.sleep(0.3)
            assert not task.done()
        assert any(v.ap.armed for v in sim.vehicles)
        with pytest.raises(asyncio.CancelledError):
            await asyncio.wait_for(task, 120)
        assert _down(sim), [(v.ap.armed, v.ap.landed_state) for v in sim.vehicles]
        assert log.end_states == ["landed and disarmed"] * 3, log.end_states
        assert log.aborted == "cancelled (SIGTERM)"
        assert any("still bringing the vehicles down" in s and "vehicle 1 (" in s for s in said), said


async def test_an_abort_while_aborting_is_answered_and_leaves_the_safe_end_running():
    stop = FlightStop(lambda s: None)
    hold = asyncio.Event()

    async def safe_end():
        await hold.wait()

    async def flight():
        await stop.run_safe_end(safe_end(), [], AbortAction.LAND)

    stop.flight_task = asyncio.create_task(flight())
    await asyncio.sleep(0.05)
    assert stop.ending
    for _ in range(3):  # abort requests are not an operator's signals: they never abandon it
        assert "still bringing the vehicles down" in stop.ask("abort request a2")
    assert not stop.flight_task.done() and stop.abandoned_by is None
    hold.set()
    await asyncio.wait_for(stop.flight_task, 5)


async def test_a_third_signal_in_quick_succession_tells_every_vehicle_to_land_once_more_then_leaves():
    async with _flight_in_offboard() as (sim, links, log, said, stop, task):
        stop.ask("Ctrl-C", operator_signal=True)
        await links[0].wait_until(lambda t: t.mode is FlightMode.HOLD, 20.0, "holding")
        assert "another within 3 s" in stop.ask("Ctrl-C", operator_signal=True)
        assert "abandoned" in stop.ask("Ctrl-C", operator_signal=True)
        with pytest.raises(asyncio.CancelledError):
            await asyncio.wait_for(task, 10)
        assert stop.abandoned_by == "Ctrl-C"
        assert any(s.startswith("still in the air") for s in log.end_states), log.end_states
        assert "the safe end was abandoned by Ctrl-C" in log.events
        assert any("told once more to land: vehicle 1 (" in s for s in said), said
        # told once more, each vehicle lands on its own, as it was told
        await asyncio.sleep(60.0 / SPEED)
        for v in sim.vehicles:
            assert v.ap.mode is FlightMode.LAND or not v.ap.armed, v.ap.mode
