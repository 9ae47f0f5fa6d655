"""The preflight takes only vehicles disarmed on the ground: one armed or in the air (a previous flight's,
a pilot's) is refused by name, before anything is armed; the service's pick skips it."""

import asyncio
import re

import pytest

from gcs.flight.errors import PreflightRefused
from gcs.flight.preflight import PreflightOptions, vehicles_ready
from gcs.service.flying import pick_vehicles
from gcs.service.schema import FlyRequest
from gcs.vehicles import commands
from gcs.vehicles.link import MavlinkSocket
from sim.server import Simulator
from tests.gcs.conftest import shared_port_config
from tests.sim.conftest import free_udp_port


async def test_an_armed_or_airborne_vehicle_is_refused_by_name_and_skipped_by_the_service():
    port = free_udp_port()
    async with Simulator(shared_port_config(4, port)) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(4, timeout_s=10)
        await asyncio.gather(*(commands.wait_ready(l, 10) for l in links))
        await commands.arm(links[1])
        await commands.takeoff(links[1], 10.0)
        await links[1].wait_until(lambda t: (t.alt_rel_m or 0) > 3.0, 20, "climbing")
        with pytest.raises(PreflightRefused) as refused:
            await vehicles_ready(links[:3], PreflightOptions())
        assert "vehicle 2 is armed" in str(refused.value) and "\n" not in str(refused.value), refused.value
        assert not any(v.ap.armed for k, v in enumerate(sim.vehicles) if k != 1)
        by_id = {l.system_id: l for l in links}
        picked = pick_vehicles(FlyRequest(id="f1", action="fly", goal=(48, 40, 26)), by_id)
        assert [l.system_id for l in picked] == [1, 3, 4]  # the lowest ids on the ground
        named = pick_vehicles(FlyRequest(id="f2", action="fly", goal=(48, 40, 26), vehicles=(1, 2, 3)), by_id)
        assert isinstance(named, str) and "vehicle 2 is armed" in named, named
        await commands.land(links[1])
        await commands.wait_landed_disarmed(links[1], 60)
        await vehicles_ready(links[:3], PreflightOptions())  # down again: taken


async def test_the_preflight_asks_for_the_rates_it_needs_and_refuses_a_link_that_cannot_give_them():
    """PX4's GCS link in its normal mode streams LOCAL_POSITION_NED at 1 Hz (and the simulator's, as PX4's):
    the preflight asks for 10 Hz
    (SET_MESSAGE_INTERVAL), counts what comes over its vehicle's clock, and flies; a link whose data rate
    holds every stream to 1 Hz whatever is asked is refused by name, nothing armed."""
    from gcs.vehicles.rates import count_rates

    port = free_udp_port()
    cfg = shared_port_config(2, port)
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(2, timeout_s=10)
        before = await count_rates(links[0], ["LOCAL_POSITION_NED"], 3.0)
        assert before["LOCAL_POSITION_NED"] < 1.5
        await vehicles_ready(links, PreflightOptions())
        after = await count_rates(links[0], ["LOCAL_POSITION_NED", "EXTENDED_SYS_STATE"], 3.0)
        assert after["LOCAL_POSITION_NED"] > 8.0 and after["EXTENDED_SYS_STATE"] > 1.5, after
        sim.set_faults(1, "gcs", max_stream_hz=1.0)
        with pytest.raises(PreflightRefused) as refused:
            await vehicles_ready(links, PreflightOptions())
        text = str(refused.value)
        got = re.search(r"vehicle 2 sends LOCAL_POSITION_NED at ([0-9.]+) Hz of its time \(asked 10 Hz", text)
        assert got and float(got.group(1)) < 2.0, text
        assert "vehicle 1" not in text and "\n" not in text, text
        assert not any(v.ap.armed for v in sim.vehicles)
