"""The whole pipeline on the built-in simulator: plan (a shorter Case 2 route), fly offboard, land, measure.

Also the safety watch: a cut link makes the formation hold and land, with nothing left armed.
"""

import asyncio
from dataclasses import replace

import numpy as np
import pytest

from gcs.flight.fly import fly_formation
from gcs.flight.options import AbortAction, FlightOptions
from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start
from gcs.jobs.flights import plan_case, run_demo
from gcs.protocol.geo import EnuFrame
from gcs.vehicles.link import MavlinkSocket
from gcs.protocol.px4 import FlightMode
from sim.server import SimConfig, Simulator, VehiclePorts
from tests.sim.conftest import FAST_DESCENT, free_udp_port, offboard_loss_after_a_wall_second

SHORT_GOAL = (48, 40, 26)


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    # 6x: the simulator shares the event loop with the ground station, and the cores with another test
    summary, lines = run_demo(out, speed=6.0, goal_ijk=SHORT_GOAL, hold_level=False)
    return out, summary, lines


def test_demo_flies_the_plan_within_one_cell_and_lands(demo_run):
    out, s, lines = demo_run
    assert s.aborted is None, s.aborted
    assert s.samples > 50
    assert s.max_tracking_error_cells <= 1.0
    assert s.min_separation_m >= 30.0
    assert s.min_height_above_terrain_m > 0
    assert s.all_landed_disarmed


def test_demo_writes_the_run_folder(demo_run):
    out, s, lines = demo_run
    for name in ("flight.tlog", "trajectories.csv", "waypoints_leader.plan", "waypoints_follower_1.plan",
                 "tracks.png", "altitude.png", "separation_tracking.png", "summary.json", "summary.txt"):
        assert (out / name).stat().st_size > 0, name
    from gcs.vehicles.tlog import read_tlog
    kinds = {m.get_type() for _, m in read_tlog(out / "flight.tlog")}
    assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG", "COMMAND_ACK"} <= kinds
    # the preflight's spread-out is flown, not searched again from the hover points
    assert "where the preflight planned the spread-out from: flying its legs" in (out / "run.log").read_text()


@pytest.mark.parametrize("fault, why", [("cut", "link to vehicle 3 lost"), ("hold", "vehicle 2 left offboard"),
                                        ("separation", "apart (safe distance 1000 m)"),
                                        ("tracking", "off its trajectory (bound 0.2 m"),
                                        ("hold-then-return", "vehicle 2 left offboard")])
async def test_a_fault_holds_and_lands_everyone(fault, why):
    plan = plan_case("case2", SHORT_GOAL, hold_level=False)
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    port = free_udp_port()
    cfg = SimConfig(homes, tuple(VehiclePorts(0, port, None, None) for _ in homes), speed=10.0, preflight_s=0.5,
                    params=FAST_DESCENT)
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(3, timeout_s=10)
        # the watch's own bounds, set so that the real flight crosses them once in formation
        bounds = {"separation": dict(safe_distance_m=1000.0), "tracking": dict(max_tracking_cells=0.2 / 15.0)}
        opts = FlightOptions(time_scale=10.0, rate_hz=40.0, **{"safe_distance_m": 30.0, **bounds.get(fault, {})})
        if fault == "hold-then-return":
            opts = replace(opts, abort_action=AbortAction.RETURN)
        task = asyncio.create_task(fly_formation(links, plan, EnuFrame(DEFAULT_ORIGIN), opts))
        await links[0].wait_until(lambda t: t.mode is not None and t.mode.name == "OFFBOARD", 30.0, "offboard")
        await asyncio.sleep(2.0)
        if fault == "cut":
            sim.set_faults(2, "gcs", cut=True)  # vehicle 3 goes silent
            await asyncio.sleep(3.5)
            sim.set_faults(2, "gcs", cut=False)
        elif fault in ("hold", "hold-then-return"):
            sim.vehicles[1].ap._set_mode(FlightMode.HOLD, user=True)  # as a pilot's switch would
        log = await asyncio.wait_for(task, 120)
    assert log.aborted is not None and why in log.aborted, log.aborted
    if fault == "tracking":
        assert log.in_formation[-1]  # tracking is watched in the formation's flight
    if fault == "separation":  # separation from take-off to touch-down: tripped once two are above 12 m
        assert not log.in_formation[-1]
    assert all(log.landed_disarmed)
    assert not any(v.ap.armed for v in sim.vehicles)
    if fault == "hold-then-return":  # each flew back to its own home and landed there
        for link, v in zip(links, sim.vehicles):
            assert any(c.mode is FlightMode.RETURN for c in link.telemetry.mode_changes)
            assert np.hypot(v.ap.kin.n_m - v.ap.home_ned[0], v.ap.kin.e_m - v.ap.home_ned[1]) < 3.0


def test_mission_legs_keep_the_plans_timing():
    from gcs.flight.mission_flight import formation_mission, leg_speeds_mps, nearest_on_path
    from gcs.protocol.px4 import MAVLINK as M

    plan = plan_case("case2", SHORT_GOAL)
    tr = plan.trajectories[1]
    items = formation_mission(tr, EnuFrame(DEFAULT_ORIGIN), max_points=20)
    speeds = [it.params[1] for it in items if it.command == M.MAV_CMD_DO_CHANGE_SPEED]
    assert len(speeds) == 19 and speeds == leg_speeds_mps(tr, 20)
    assert [it.command for it in items][-1] == M.MAV_CMD_NAV_LAND
    assert 0.5 <= min(speeds) and max(speeds) <= 8.0 * 1.05  # within the vehicles' speed
    path = np.array([[0.0, 0, 0], [10, 0, 0], [10, 10, 0]])
    assert np.allclose(nearest_on_path(path, np.array([4.0, 3.0, 1.0])), [4, 0, 0])
    assert np.allclose(nearest_on_path(path, np.array([12.0, 7.0, 0.0])), [10, 7, 0])


async def test_a_simulator_slower_than_asked_is_flown_on_its_own_clock():
    """The ground station is told 12x, the simulator runs at 6x or less (as one on a busy machine would): the
    setpoints follow the vehicles' time_boot_ms, the formation tracks within one cell, and the report
    gives the measured scale."""
    from gcs.report.flight_report import summarize

    plan = plan_case("case2", SHORT_GOAL, hold_level=False)
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    port = free_udp_port()
    cfg = SimConfig(homes, tuple(VehiclePorts(0, port, None, None) for _ in homes), speed=6.0, preflight_s=0.5,
                    params=FAST_DESCENT + offboard_loss_after_a_wall_second(6.0))
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(3, timeout_s=10)
        log = await asyncio.wait_for(fly_formation(links, plan, EnuFrame(DEFAULT_ORIGIN),
                                                   FlightOptions(time_scale=12.0, rate_hz=60.0)), 300)
    s = summarize(log, plan)
    assert s.aborted is None, s.aborted
    assert s.max_tracking_error_cells <= 1.0
    assert s.all_landed_disarmed and not any(v.ap.armed for v in sim.vehicles)
    assert 1.0 < log.time_scale < 6.3, log.time_scale


async def test_a_vehicle_climbing_slower_than_planned_holds_the_staggered_climb_for_it():
    """Three vehicles 5 m apart climb one after another; the first (the highest) climbs at 1 m/s where
    the plan and its parameters say 2.5: the spread-out waits for it (the next climbs only once it is
    seen high enough), nobody comes within the safe distance, and the flight completes."""
    from gcs.report.flight_report import summarize
    from sim.server import line_of_homes

    plan = plan_case("case2", SHORT_GOAL, hold_level=False)
    homes = line_of_homes(3, homes_under_start(plan, DEFAULT_ORIGIN)[0], spacing_m=5.0)
    port = free_udp_port()
    cfg = SimConfig(homes, tuple(VehiclePorts(0, port, None, None) for _ in homes), speed=10.0, preflight_s=0.5,
                    params=FAST_DESCENT + offboard_loss_after_a_wall_second(10.0))
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        sim.set_faults(0, "vehicle", climb_mps=1.0)
        links = await sock.wait_vehicles(3, timeout_s=10)
        log = await asyncio.wait_for(fly_formation(links, plan, EnuFrame(DEFAULT_ORIGIN),
                                                   FlightOptions(time_scale=10.0, rate_hz=60.0)), 400)
    s = summarize(log, plan)
    assert s.aborted is None, s.aborted
    assert s.min_separation_m >= 30.0
    assert any("the spread-out waited" in e for e in log.events), log.events
    assert s.all_landed_disarmed and not any(v.ap.armed for v in sim.vehicles)


async def test_a_vehicle_that_disarmed_itself_before_its_take_off_is_armed_and_sent_up_again():
    """PX4 disarms a vehicle left on the ground COM_DISARM_PRFLT after arming ("Disarmed by auto preflight
    disarming"), which at a high time scale a slow take-off command can miss: the climb wait arms it and
    sends it up once more."""
    from gcs.flight.fly import TAKEOFF_ALT_M, _climbed
    from gcs.vehicles import commands
    from tests.gcs.conftest import shared_port_config

    port = free_udp_port()
    async with Simulator(shared_port_config(2, port)) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(2, timeout_s=10)
        await asyncio.gather(*(commands.wait_ready(l, 10) for l in links))
        sim.set_param("COM_DISARM_PRFLT", 1.0)
        await commands.arm(links[1])
        await links[1].wait_until(lambda t: not t.armed, 10, "disarmed by itself")
        sim.set_param("COM_DISARM_PRFLT", 10.0)
        await commands.arm(links[0])
        await commands.takeoff(links[0], TAKEOFF_ALT_M)
        await asyncio.wait_for(_climbed(links, FlightOptions()), 60)
        assert all(v.ap.armed and not v.ap.kin.on_ground for v in sim.vehicles)
        for l in links:
            await commands.land(l)
        await asyncio.gather(*(commands.wait_landed_disarmed(l, 60) for l in links))
