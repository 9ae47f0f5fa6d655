"""The local frame as PX4 has it: LOCAL_POSITION_NED about the EKF origin, which PX4 sends once at
boot and on request, and which is not home (px4-behaviour.md, "Frames and origin")."""

import asyncio

import numpy as np

from gcs.protocol.geo import NedFrame
from gcs.vehicles import commands
from gcs.vehicles.link import MavlinkSocket
from sim.server import Simulator
from tests.gcs.conftest import shared_port_config
from tests.sim.conftest import free_udp_port


async def test_a_late_ground_station_asks_for_the_origin_and_never_takes_home_for_it():
    port = free_udp_port()
    async with Simulator(shared_port_config(1, port)):
        await asyncio.sleep(1.0)  # the vehicle booted and sent its one GPS_GLOBAL_ORIGIN to nobody
        async with MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
            link = await sock.vehicle(1, timeout_s=5.0)
            await link.wait_until(lambda t: t.home is not None and t.local_ned_m is not None, 5.0, "home")
            await asyncio.sleep(1.0)
            assert link.telemetry.ekf_origin is None and link.telemetry.local_origin is None  # not streamed
            await commands.request_frames(link, 5.0)
            origin, home = link.telemetry.local_origin, link.telemetry.home
            assert origin is not None and origin != home
            # on the ground the vehicle sits at its home: in the origin's frame, not at (0, 0, 0)
            home_in_frame = NedFrame(origin).from_geodetic([home.lat_deg, home.lon_deg, home.alt_amsl_m])
            assert np.linalg.norm(home_in_frame) > 1.0
            assert np.allclose(link.telemetry.local_ned_m, home_in_frame, atol=0.05)


async def test_the_origin_is_sent_once_at_boot_to_a_ground_station_already_listening():
    port = free_udp_port()
    async with MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        seen = []
        async with Simulator(shared_port_config(1, port)):
            link = await sock.vehicle(1, timeout_s=5.0)
            link.on_message(lambda m: seen.append(m) if m.get_type() == "GPS_GLOBAL_ORIGIN" else None)
            await asyncio.sleep(3.0)
        assert link.telemetry.ekf_origin is not None
        assert len(seen) <= 1  # once (it may have come before the first heartbeat was heard)
