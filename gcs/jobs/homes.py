"""Where the vehicles stand, before anything is planned: ``fm2gcs fly --goal LAT,LON,AGL`` plans from the
leader's home over the ground it stands on, so it asks the vehicles first (their HOME_POSITION), then
closes the links; the flight opens them again."""

from __future__ import annotations

import asyncio
from contextlib import AsyncExitStack

from gcs.flight.run import hear_vehicles
from gcs.protocol.geo import GeoPoint
from gcs.protocol.signing import SigningKey
from gcs.vehicles.commands import request_frames
from gcs.vehicles.link import MavlinkSocket

#: How long the vehicles have to say where their homes are.
HOMES_TIMEOUT_S = 15.0


async def _homes(urls: list[str], count: int, signing: SigningKey | None, timeout_s: float) -> dict[int, GeoPoint]:
    async with AsyncExitStack() as stack:
        socks = [await stack.enter_async_context(MavlinkSocket(u, signing=signing)) for u in urls]
        links = await hear_vehicles(socks, count)
        await asyncio.gather(*(request_frames(link, timeout_s) for link in links))
        return {link.system_id: link.telemetry.home for link in links}


def vehicle_homes(urls: list[str], count: int, signing: SigningKey | None = None,
                  timeout_s: float = HOMES_TIMEOUT_S) -> dict[int, GeoPoint]:
    """The homes of the ``count`` vehicles a flight would take (the lowest system ids heard on ``urls``),
    by system id; LinkTimeout when they are not heard or do not say."""
    return asyncio.run(_homes(urls, count, signing, timeout_s))


def leader_home(homes: dict[int, GeoPoint], anchor: int | None) -> tuple[int, GeoPoint]:
    """The vehicle the plan starts from (``anchor``, else the lowest system id) and its home."""
    sysid = anchor if anchor is not None else min(homes)
    if sysid not in homes:
        from gcs.flight.errors import PreflightRefused

        raise PreflightRefused(f"--anchor {sysid}: no such vehicle (heard {sorted(homes)})")
    return sysid, homes[sysid]
