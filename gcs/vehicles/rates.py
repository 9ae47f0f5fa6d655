"""The message rates a flight needs, asked of each vehicle (MAV_CMD_SET_MESSAGE_INTERVAL) and checked by
what arrives.

PX4 scales its GCS link's streams with the link's data rate: over a radio in its normal mode it sends
LOCAL_POSITION_NED at about 1 Hz, while the watch, the tracking check and the replanner read it.
So before a flight the ground station asks every vehicle for what it reads, at the rates it wants,
and then counts what comes over a few seconds of the vehicle's own clock (its ``time_boot_ms``: a
simulator at 10x sends ten times as many per wall second). A vehicle that sends less than a flight
needs is refused before anything arms; one that answers the request with a refusal but sends enough
anyway flies (the check is what arrives, not the answer).
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass

from gcs.protocol.px4 import MAVLINK as M
from gcs.vehicles.commands import send_command
from gcs.vehicles.errors import VehicleError
from gcs.vehicles.link import VehicleLink

#: Message -> (asked Hz, least Hz a flight needs), both of the vehicle's own time.
FLIGHT_RATES_HZ = {
    "LOCAL_POSITION_NED": (10.0, 2.0),   # the watch, the tracking check, the replanner
    "GLOBAL_POSITION_INT": (10.0, 2.0),  # a lost follower's positions, the report
    "EXTENDED_SYS_STATE": (2.0, 0.5),    # landed state: the take-off and the safe end
    "SYS_STATUS": (1.0, 0.2),            # the battery watch
    # read by no flight: asked down, so that a link (and the simulator, and PX4's rate multiplier on a
    # radio) spends its bandwidth on what is read (PX4 streams ATTITUDE at 15 Hz by default)
    "ATTITUDE": (2.0, 0.0),
    "GPS_RAW_INT": (1.0, 0.0),
    "VFR_HUD": (1.0, 0.0),
}
#: Seconds of the vehicle's time over which what arrives is counted.
COUNT_S = 3.0


@dataclass(frozen=True)
class StreamRate:
    """One message's rate on a link: what was asked, what the vehicle answered, what arrived (Hz of its time)."""

    name: str
    asked_hz: float
    needed_hz: float
    answer: str
    measured_hz: float

    @property
    def enough(self) -> bool:
        """What arrives is at least what a flight needs."""
        return self.measured_hz >= self.needed_hz


async def ask_rates(link: VehicleLink, rates: dict[str, tuple[float, float]] = FLIGHT_RATES_HZ) -> dict[str, str]:
    """Ask for every message of ``rates`` at its rate; each one's answer ("accepted", or why not)."""
    answers = {}
    for name, (hz, _) in rates.items():
        mid = getattr(M, f"MAVLINK_MSG_ID_{name}")
        try:
            await send_command(link, M.MAV_CMD_SET_MESSAGE_INTERVAL, (mid, 1e6 / hz, 0, 0, 0, 0, 0),
                               label=f"SET_MESSAGE_INTERVAL {name}")
            answers[name] = "accepted"
        except VehicleError as e:
            answers[name] = str(e)
    return answers


async def count_rates(link: VehicleLink, names, count_s: float = COUNT_S, timeout_s: float = 30.0) -> dict[str, float]:
    """Messages of ``names`` per second of the vehicle's own time, counted over ``count_s`` of it (its
    ``time_boot_ms``); TimeoutError when its clock has not run that long within ``timeout_s`` wall seconds."""
    counts = {n: 0 for n in names}
    first: list[float] = []

    def on_message(msg) -> None:
        kind = msg.get_type()
        if kind in counts and first:
            counts[kind] += 1
        if not first and link.telemetry.boot_s is not None:
            first.append(link.telemetry.boot_s)

    stop = link.on_message(on_message)
    try:
        async with asyncio.timeout(timeout_s):
            while not first or (link.telemetry.boot_s or 0.0) - first[0] < count_s:
                await asyncio.sleep(0.05)
    finally:
        stop()
    span = link.telemetry.boot_s - first[0]
    return {n: c / span for n, c in counts.items()}


async def check_rates(link: VehicleLink, rates: dict[str, tuple[float, float]] = FLIGHT_RATES_HZ) -> list[StreamRate]:
    """Ask for the rates, then count what arrives; one :class:`StreamRate` per message."""
    answers = await ask_rates(link, rates)
    measured = await count_rates(link, list(rates))
    return [StreamRate(n, hz, need, answers[n], measured[n]) for n, (hz, need) in rates.items()]
