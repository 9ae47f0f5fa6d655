"""The whole pipeline on the built-in simulator: plan (a shorter Case 2 route), fly offboard, land, measure.

Also the safety watch: a cut link makes the formation hold and land, with nothing left armed.
"""

import asyncio

import pytest

from gcs.demo import DEFAULT_ORIGIN, homes_under_start, plan_case, run_demo
from gcs.flight import FlightOptions, fly_formation
from gcs.geo import EnuFrame
from gcs.link import MavlinkSocket
from gcs.px4 import FlightMode
from sim.server import SimConfig, Simulator, VehiclePorts
from tests.sim.conftest import free_udp_port

SHORT_GOAL = (48, 40, 26)


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    summary, lines = run_demo(out, speed=10.0, goal_ijk=SHORT_GOAL)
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
    from gcs.tlog import read_tlog
    kinds = {m.get_type() for _, m in read_tlog(out / "flight.tlog")}
    assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG", "COMMAND_ACK"} <= kinds


@pytest.mark.parametrize("fault, why", [("cut", "link to vehicle 3 lost"), ("hold", "vehicle 2 left offboard")])
async def test_a_fault_holds_and_lands_everyone(fault, why):
    plan = plan_case("case2", SHORT_GOAL)
    homes = homes_under_start(plan, DEFAULT_ORIGIN)
    port = free_udp_port()
    cfg = SimConfig(homes, tuple(VehiclePorts(0, port, None, None) for _ in homes), speed=10.0, preflight_s=0.5)
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(3, timeout_s=10)
        opts = FlightOptions(time_scale=10.0, rate_hz=40.0, safe_distance_m=30.0)
        task = asyncio.create_task(fly_formation(links, plan, EnuFrame(DEFAULT_ORIGIN), opts))
        await links[0].wait_until(lambda t: t.mode is not None and t.mode.name == "OFFBOARD", 30.0, "offboard")
        await asyncio.sleep(2.0)
        if fault == "cut":
            sim.set_faults(2, "gcs", cut=True)  # vehicle 3 goes silent
            await asyncio.sleep(3.5)
            sim.set_faults(2, "gcs", cut=False)
        else:
            sim.vehicles[1].ap._set_mode(FlightMode.HOLD, user=True)  # as a pilot's switch would
        log = await asyncio.wait_for(task, 120)
    assert log.aborted is not None and why in log.aborted
    assert all(log.landed_disarmed)
    assert not any(v.ap.armed for v in sim.vehicles)
