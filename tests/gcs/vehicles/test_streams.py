"""Telemetry as async iterators, against the simulator over real UDP."""

import asyncio
from contextlib import aclosing

from gcs.protocol.px4 import FlightMode
from gcs.vehicles import commands


async def test_position_iterator_yields_fresh_positions(gcs_and_sim):
    _, sim, link = gcs_and_sim
    home = sim.vehicles[0].ap.home
    got = []
    async with asyncio.timeout(5), aclosing(link.position()) as positions:
        async for p in positions:
            got.append(p)
            if len(got) == 3:
                break
    assert all(abs(p.lat_deg - home.lat_deg) < 1e-5 and abs(p.alt_amsl_m - home.alt_amsl_m) < 1.0 for p in got)
    assert not link._listeners  # closing the iterator stops listening


async def test_mode_arming_and_texts_as_changes(gcs_and_sim):
    _, _, link = gcs_and_sim

    async def first(it, want):
        async with asyncio.timeout(5):
            async for v in it:
                if want(v):
                    return v

    texts = asyncio.create_task(first(link.status_text(), lambda st: "Armed" in st[1]))
    armed = asyncio.create_task(first(link.armed(), lambda a: a))
    await asyncio.sleep(0)
    await commands.arm(link)
    assert await armed is True
    assert "Armed by external command" in (await texts)[1]
    modes = asyncio.create_task(first(link.flight_mode(), lambda m: m is FlightMode.TAKEOFF))
    await asyncio.sleep(0)
    await commands.takeoff(link, 5.0)
    assert await modes is FlightMode.TAKEOFF
