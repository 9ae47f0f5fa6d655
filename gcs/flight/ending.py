"""The safe end of a flight: hold, then land or return, and wait until every vehicle is down."""

from __future__ import annotations

import asyncio

from gcs.flight.log import FlightLog
from gcs.flight.options import AbortAction
from gcs.vehicles import commands
from gcs.vehicles.errors import VehicleError
from gcs.vehicles.link import VehicleLink

async def safe_end(links: list[VehicleLink], action: AbortAction, log: FlightLog, timeout_s: float,
                    hold_first: bool) -> None:
    """Hold, then land or return; wait until landed; disarm whatever is still armed on the ground."""
    if hold_first:
        for r in await asyncio.gather(*(commands.hold(l) for l in links), return_exceptions=True):
            if isinstance(r, Exception):
                log.events.append(f"hold: {r}")
    end = commands.land if action is AbortAction.LAND else commands.return_to_launch
    for r in await asyncio.gather(*(end(l) for l in links), return_exceptions=True):
        if isinstance(r, Exception):
            log.events.append(f"{action.value}: {r}")
    results = await asyncio.gather(*(commands.wait_landed_disarmed(l, timeout_s) for l in links),
                                   return_exceptions=True)
    log.landed_disarmed = [not isinstance(r, Exception) for r in results]
    for l, ok in zip(links, log.landed_disarmed):
        if not ok and l.telemetry.armed:
            try:
                await commands.disarm(l, force=not l.connected)
            except VehicleError as e:
                log.events.append(f"vehicle {l.system_id}: could not disarm: {e}")
