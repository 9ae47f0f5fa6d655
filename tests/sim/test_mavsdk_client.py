"""MAVSDK (the mavsdk 4.x native binding, an independent MAVLink implementation) flies the simulator."""

import asyncio
import math

import pytest

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")
from mavsdk.asyncio import Configuration, Mavsdk  # noqa: E402

from sim.server import Simulator  # noqa: E402
from tests.sim.conftest import sim_config  # noqa: E402


async def first(gen, pred=lambda v: True, timeout=20.0):
    async def _f():
        async for v in gen:
            if pred(v):
                return v
    return await asyncio.wait_for(_f(), timeout)


async def test_mavsdk_health_home_arm_takeoff_offboard_land_disarm():
    cfg = sim_config(speed=1.0)
    async with Simulator(cfg) as sim:
        api_remote = cfg.ports[0].api_remote
        from mavsdk.component_type import ComponentType
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mav:
            await mav.add_any_connection(f"udpin://127.0.0.1:{api_remote}")
            system = await mav.first_autopilot(timeout_s=10.0)
            assert system is not None
            from mavsdk.asyncio.plugins.action import ActionAsync
            from mavsdk.asyncio.plugins.offboard import OffboardAsync
            from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
            from mavsdk.plugins.offboard import PositionNedYaw
            tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            health = await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok)
            assert health.is_local_position_ok
            home = await first(tel.subscribe_home())
            assert home.latitude_deg == pytest.approx(47.397742, abs=1e-6)
            await action.set_takeoff_altitude(5.0)
            await action.arm()
            assert await first(tel.subscribe_armed(), lambda a: a)
            await action.takeoff()
            pos = await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 4.0, timeout=20)
            assert pos.relative_altitude_m < 6.5
            await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -5.0, 0.0))
            await offboard.start()
            await offboard.set_position_ned(PositionNedYaw(8.0, 4.0, -7.0, 0.0))
            pv = await first(tel.subscribe_position_velocity_ned(),
                             lambda p: math.dist((p.position.north_m, p.position.east_m, p.position.down_m), (8, 4, -7)) < 0.5,
                             timeout=25)
            assert pv.position.north_m == pytest.approx(8.0, abs=0.5)
            await offboard.stop()
            await action.land()
            assert await first(tel.subscribe_armed(), lambda a: not a, timeout=40) is False
            assert sim.vehicles[0].ap.kin.on_ground


async def test_mavsdk_uploads_downloads_and_flies_a_mission():
    cfg = sim_config(speed=2.0)
    async with Simulator(cfg) as sim:
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mission import MissionAsync
        from mavsdk.component_type import ComponentType
        from mavsdk.plugins.mission import MissionItem, MissionPlan

        home = sim.vehicles[0].ap.home
        async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mav:
            await mav.add_any_connection(f"udpin://127.0.0.1:{cfg.ports[0].api_remote}")
            system = await mav.first_autopilot(timeout_s=10.0)
            mission, action = MissionAsync(system), ActionAsync(system)
            dlat = 12.0 / 111_200
            items = [MissionItem(latitude_deg=home.lat_deg + f * dlat, longitude_deg=home.lon_deg, relative_altitude_m=6.0,
                                 is_fly_through=True, acceptance_radius_m=1.0) for f in (0.5, 1.0, 1.5)]
            await mission.upload_mission(MissionPlan(items))
            back = await mission.download_mission()
            assert len(back.mission_items) == 3
            assert back.mission_items[2].latitude_deg == pytest.approx(home.lat_deg + 1.5 * dlat, abs=1e-6)
            await asyncio.sleep(0.5)
            await action.arm()
            await mission.start_mission()

            async def finished():
                while not await mission.is_mission_finished():
                    await asyncio.sleep(0.2)
            await asyncio.wait_for(finished(), 40)
            n = sim.vehicles[0].ap.kin.n_m - sim.vehicles[0].ap.home_ned[0]  # north of home
            assert n == pytest.approx(18.0, abs=1.5)
            await action.land()
            await asyncio.wait_for(_until(lambda: not sim.vehicles[0].ap.armed), 40)


async def _until(pred):
    while not pred():
        await asyncio.sleep(0.1)
