"""Telemetry as async iterators (as MAVSDK-Python's ``async for position in drone.telemetry.position()``),
beside the current-state object :class:`~gcs.vehicles.telemetry.VehicleTelemetry`.

Each iterator listens from the moment it is first awaited and keeps at most ``queue_size`` values
(dropping the oldest, so a slow consumer sees the newest). It stops listening when it is closed:
at once with ``async with contextlib.aclosing(link.position()) as it``, or when it is collected
after a ``break``.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from typing import TYPE_CHECKING, Any

from gcs.protocol.geo import GeoPoint
from gcs.protocol.px4 import FlightMode, LandedState
from gcs.vehicles.telemetry import VehicleTelemetry

if TYPE_CHECKING:
    from gcs.vehicles.link import VehicleLink

QUEUE_SIZE = 16


async def values(link: "VehicleLink", msg_types: tuple[str, ...], read: Callable[[Any, VehicleTelemetry], Any],
                 *, only_changes: bool = False, queue_size: int = QUEUE_SIZE) -> AsyncIterator[Any]:
    """``read(msg, telemetry)`` of every message of ``msg_types`` from the vehicle (after the telemetry
    has folded it in; a None is not yielded); with ``only_changes`` a value equal to the last one is
    not repeated."""
    queue: asyncio.Queue = asyncio.Queue(maxsize=queue_size)

    def on_message(msg) -> None:
        if msg.get_type() in msg_types:
            value = read(msg, link.telemetry)
            if value is None:
                return
            if queue.full():
                queue.get_nowait()
            queue.put_nowait(value)

    stop = link.on_message(on_message)
    last: Any = object()
    try:
        while True:
            value = await queue.get()
            if only_changes and value == last:
                continue
            last = value
            yield value
    finally:
        stop()


def position(link: "VehicleLink") -> AsyncIterator[GeoPoint]:
    """Every GLOBAL_POSITION_INT as a GeoPoint (altitude AMSL)."""
    return values(link, ("GLOBAL_POSITION_INT",), lambda m, t: t.position)


def flight_mode(link: "VehicleLink") -> AsyncIterator[FlightMode | None]:
    """The PX4 mode at each change seen in HEARTBEATs (None for a mode not in :class:`FlightMode`)."""
    return values(link, ("HEARTBEAT",), lambda m, t: t.mode, only_changes=True)


def armed(link: "VehicleLink") -> AsyncIterator[bool]:
    """The arming state at each change seen in HEARTBEATs."""
    return values(link, ("HEARTBEAT",), lambda m, t: t.armed, only_changes=True)


def landed_state(link: "VehicleLink") -> AsyncIterator[LandedState | None]:
    """EXTENDED_SYS_STATE's landed state at each change."""
    return values(link, ("EXTENDED_SYS_STATE",), lambda m, t: t.landed_state, only_changes=True)


def status_text(link: "VehicleLink") -> AsyncIterator[tuple[int, str]]:
    """(severity, text) of each whole STATUSTEXT (a long text's chunks reassembled first)."""
    seen = [link.telemetry.texts_received]

    def read(msg, t: VehicleTelemetry):
        if t.texts_received == seen[0]:
            return None  # a chunk of a text not yet whole
        seen[0] = t.texts_received
        return t.statustexts[-1][1:]

    return values(link, ("STATUSTEXT",), read)
