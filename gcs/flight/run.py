"""Connect to the vehicles of a plan and fly it: every vehicle heard on the sockets, by system id,
every packet recorded to the run's tlog."""

from __future__ import annotations

import logging
import asyncio
import time
from contextlib import AsyncExitStack
from pathlib import Path as FsPath

from gcs.flight.fly import fly_formation
from gcs.flight.log import FlightLog
from gcs.flight.options import FlightOptions
from gcs.protocol.geo import EnuFrame, GeoPoint
from gcs.vehicles.errors import LinkTimeout
from gcs.vehicles.link import MavlinkSocket
from gcs.vehicles.tlog import TlogWriter
from planner.formation import FormationPlan

logger = logging.getLogger(__name__)


async def fly_on_sockets(socks: list[MavlinkSocket], n_vehicles: int, plan: FormationPlan, origin: GeoPoint,
                         opts: FlightOptions, progress=None, log: FlightLog | None = None) -> FlightLog:
    """Wait until ``n_vehicles`` are heard on the open sockets (by system id), then fly the plan."""
    say = progress or logger.info
    end = time.monotonic() + 30.0
    while sum(len(s.vehicles) for s in socks) < n_vehicles:
        if time.monotonic() > end:
            raise LinkTimeout(f"heard {sum(len(s.vehicles) for s in socks)} of {n_vehicles} vehicles on "
                              f"{', '.join(str(s.spec) for s in socks)} within 30 s")
        await asyncio.sleep(0.1)
    links = sorted((v for s in socks for v in s.vehicles.values()), key=lambda v: v.system_id)[:n_vehicles]
    say(f"{len(links)} vehicles connected: system ids {[l.system_id for l in links]}")
    return await fly_formation(links, plan, EnuFrame(origin), opts, progress, log)


async def fly_and_record(urls: list[str], n_vehicles: int, plan: FormationPlan, origin: GeoPoint, opts: FlightOptions,
                         out: FsPath, progress=None, log: FlightLog | None = None) -> FlightLog:
    """Connect to ``n_vehicles`` over ``urls`` (one socket each; a listening one may carry several),
    fly, and record every packet to ``out/flight.tlog``."""
    with TlogWriter(out / "flight.tlog") as tlog:
        async with AsyncExitStack() as stack:
            socks = [await stack.enter_async_context(MavlinkSocket(u, tlog=tlog)) for u in urls]
            return await fly_on_sockets(socks, n_vehicles, plan, origin, opts, progress, log)






