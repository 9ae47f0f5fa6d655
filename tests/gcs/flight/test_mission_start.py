"""Starting a mission on a PX4 that does not say when it has checked it (MISSION_CURRENT without
mission_state, as PX4 main of 2025-07 sends it): refused at first, asked again, then flown."""

import math

import pytest

from gcs.flight.mission_flight import once_the_mission_is_checked
from gcs.protocol.geo import deg_to_e7
from gcs.protocol.mission_item import MissionItem
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import CommandResult, MissionState
from gcs.vehicles import commands, mission
from gcs.vehicles.errors import CommandRefused
from gcs.vehicles.link import MavlinkSocket
from sim.server import Simulator
from tests.gcs.conftest import shared_port_config
from tests.sim.conftest import free_udp_port


def _takeoff_item(link) -> MissionItem:
    home = link.telemetry.home
    return MissionItem(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 0.0, 0.0, math.nan),
                       deg_to_e7(home.lat_deg), deg_to_e7(home.lon_deg), 10.0)


async def test_mission_start_is_asked_again_while_the_vehicle_cannot_say_it_has_checked_the_mission():
    port = free_udp_port()
    # half speed: the vehicle checks a new mission half a second of its time (1 s of ours) after the upload
    async with Simulator(shared_port_config(1, port, speed=0.5)) as sim, \
            MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        sim.set_faults(0, "vehicle", silent_mission_state=1)
        link = await sock.vehicle(1, timeout_s=5.0)
        await commands.wait_ready(link, 10.0)
        await link.wait_until(lambda t: t.home is not None, 10.0, "home")
        await link.wait_until(lambda t: t.mission_state is MissionState.UNKNOWN, 10.0, "a silent mission state")
        await mission.upload_verified(link, [_takeoff_item(link)])
        with pytest.raises(CommandRefused) as refused:
            await commands.start_mission(link)
        assert refused.value.result == CommandResult.DENIED and not sim.vehicles[0].ap.armed
        await once_the_mission_is_checked(link, lambda: commands.start_mission(link), "MISSION_START")
        await link.wait_until(lambda t: t.armed, 10.0, "armed by mission start")


async def test_a_refusal_from_a_vehicle_that_says_its_mission_state_is_final():
    """A vehicle that reports its mission as checked and still refuses means it (here: no mission at all)."""
    port = free_udp_port()
    async with Simulator(shared_port_config(1, port)) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        link = await sock.vehicle(1, timeout_s=5.0)
        await commands.wait_ready(link, 10.0)
        await link.wait_until(lambda t: t.mission_state is MissionState.NO_MISSION, 10.0, "no mission")
        calls = []

        async def start():
            calls.append(1)
            await commands.start_mission(link)

        with pytest.raises(CommandRefused):
            await once_the_mission_is_checked(link, start, "MISSION_START")
        assert calls == [1] and not sim.vehicles[0].ap.armed
