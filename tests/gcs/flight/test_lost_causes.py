"""A follower lost to the safety watch's other two causes, its battery below the threshold and its leaving
offboard (a pilot's switch): with ``on_lost`` reform the other two fly on to the goal, the lost one is named
with its cause and replanned around, nobody aborts, and every vehicle ends on the ground. The third cause,
a cut link, is flown in test_replan_flight.py with the vehicles in another process."""

import asyncio
from dataclasses import replace

import numpy as np
import pytest

from gcs.flight.fly import fly_formation
from gcs.flight.log import FlightLog
from gcs.flight.options import AbortAction, FlightOptions, LostPolicy
from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start
from gcs.jobs.flights import plan_case
from gcs.protocol.geo import EnuFrame
from gcs.protocol.px4 import FlightMode
from gcs.vehicles.link import MavlinkSocket
from sim.server import SimConfig, Simulator, VehiclePorts
from tests.sim.conftest import FAST_DESCENT, free_udp_port

GOAL = (60, 40, 26)
SPEED = 10.0


async def _in_formation_for(log: FlightLog, task: asyncio.Task, seconds: float, timeout_s: float) -> None:
    """Return once the formation has flown ``seconds`` (its own clock); fail if the flight ends first."""
    async with asyncio.timeout(timeout_s):
        while not (log.in_formation and log.in_formation[-1] and log.t_s[-1] >= seconds):
            assert not task.done(), f"the flight ended before the formation flew {seconds} s: {log.aborted}"
            await asyncio.sleep(0.05)


async def _fly_with_fault(opts: FlightOptions, after_s: float, fault):
    """Fly case 1 on the simulator; ``after_s`` into the formation call ``fault(sim)`` (its result is
    returned). Returns (links, log, sim, fault's result) once the flight has ended."""
    plan = plan_case("case1", GOAL)
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    port = free_udp_port()
    cfg = SimConfig(homes, tuple(VehiclePorts(0, port, None, None) for _ in homes), speed=SPEED, preflight_s=0.5,
                    params=FAST_DESCENT)
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(3, timeout_s=10)
        log = FlightLog(plan.vehicle_names)
        task = asyncio.create_task(fly_formation(links, plan, EnuFrame(DEFAULT_ORIGIN), opts, log=log))
        try:
            await _in_formation_for(log, task, after_s, 120)
            got = fault(sim)
            await asyncio.wait_for(task, 240)
        finally:
            if not task.done():
                task.cancel()
                await asyncio.wait([task], timeout=120)
    return links, log, sim, got, plan


def _at(ap) -> np.ndarray:
    return np.array([ap.kin.n_m, ap.kin.e_m])


@pytest.mark.parametrize("cause, why", [("battery", "battery "), ("pilot", "left offboard (now HOLD)")])
async def test_a_follower_lost_to_its_battery_or_its_pilot_leaves_the_other_two_flying_to_the_goal(cause, why):
    opts = FlightOptions(time_scale=SPEED, rate_hz=40.0, safe_distance_m=30.0, on_lost=LostPolicy.REFORM)

    def fault(sim):
        lost = sim.vehicles[2].ap
        if cause == "battery":  # a pack that sags below the ground station's 15 %
            lost.battery = replace(lost.battery, remaining=opts.battery_low - 0.05)
        else:
            lost._set_mode(FlightMode.HOLD, user=True)  # as a pilot's switch would
        return _at(lost)

    links, log, sim, lost_at, plan = await _fly_with_fault(opts, 15.0, fault)
    assert log.aborted is None, log.aborted
    assert [r.cause.split(":")[0] for r in log.replans] == ["follower 2 lost"], [r.cause for r in log.replans]
    assert log.replans[0].cause.startswith(f"follower 2 lost: {why}"), log.replans[0].cause
    assert any(e.startswith(f"follower 2 lost ({why}") for e in log.events), log.events
    # the other two at the goal's end of the new plan, the leader at the goal itself
    _, flown, _, in_form = log.arrays()
    goal = plan.grid.index_to_enu(GOAL)
    assert in_form[-1] and np.linalg.norm(flown[-1, 0, :2] - goal[:2]) < 2 * plan.grid.cell_m, flown[-1]
    assert all(log.landed_disarmed), log.end_states
    assert not any(v.ap.armed for v in sim.vehicles)
    # the lost one was commanded: held, then landed (the abort action) near where it was lost
    modes = [c.mode for c in links[2].telemetry.mode_changes]
    after = modes[len(modes) - modes[::-1].index(FlightMode.OFFBOARD):]
    assert FlightMode.LAND in after, modes
    # near: it braked and landed (PX4 keeps a stopped stream's last setpoint for COM_OF_LOSS_T), not
    # flown on along its trajectory (its rest was hundreds of metres)
    assert np.hypot(*(_at(sim.vehicles[2].ap) - lost_at)) < 60.0


@pytest.mark.parametrize("charge, action", [(0.12, AbortAction.LAND), (0.05, AbortAction.RETURN)])
async def test_the_leaders_low_battery_ends_the_flight_and_a_critical_one_lands_where_it_is(charge, action):
    """Below battery_low the leader aborts the formation; below battery_critical it lands where it is even
    when the others return."""
    opts = FlightOptions(time_scale=SPEED, rate_hz=40.0, safe_distance_m=30.0, abort_action=action,
                         on_lost=LostPolicy.REFORM)

    def fault(sim):
        leader = sim.vehicles[0].ap
        leader.battery = replace(leader.battery, remaining=charge)
        return _at(leader)

    links, log, sim, at, plan = await _fly_with_fault(opts, 10.0, fault)
    assert log.aborted is not None and "vehicle 1 battery at " in log.aborted, log.aborted
    assert ("it lands where it is" in log.aborted) == (charge < opts.battery_critical), log.aborted
    assert all(log.landed_disarmed), log.end_states
    modes = [c.mode for c in links[0].telemetry.mode_changes]
    assert FlightMode.LAND in modes and FlightMode.RETURN not in modes, modes
    assert np.hypot(*(_at(sim.vehicles[0].ap) - at)) < 60.0  # braked and landed there
    if action is AbortAction.RETURN:  # the others went home
        assert all(FlightMode.RETURN in [c.mode for c in l.telemetry.mode_changes] for l in links[1:])
