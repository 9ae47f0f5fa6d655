"""Telemetry logs in the QGroundControl / MAVProxy ``.tlog`` format: record and replay.

Each packet is preceded by an 8-byte big-endian timestamp, microseconds since the Unix epoch.
"""

from __future__ import annotations

import asyncio
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from pymavlink import mavutil

from gcs.vehicles.errors import VehicleError
from gcs.vehicles.telemetry import FleetTelemetry


class TlogWriter:
    """Appends every packet, in or out, with its timestamp; flushes on close.

    ``TlogWriter(None)`` holds the packets in memory until :meth:`attach` names the file (a flight's
    run folder exists only once its preflight has passed, but the log starts at the connection);
    closed unattached, it writes nothing.
    """

    def __init__(self, path: Path | None) -> None:
        self.path = Path(path) if path is not None else None
        self._held: list[bytes] | None = [] if path is None else None
        self._f = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "ab")
        self.packets = 0

    def attach(self, path: Path) -> None:
        """Write the held packets, and every later one, to ``path``."""
        if self._f is not None:
            raise ValueError(f"the tlog already writes to {self.path}")
        self.path = Path(path)
        self._f = open(self.path, "wb")  # a run folder's log is the log of this run
        self._f.write(b"".join(self._held or []))
        self._held = None

    def write(self, packet: bytes, t_unix_s: float | None = None) -> None:
        """Record one packet (raw MAVLink bytes)."""
        t = time.time() if t_unix_s is None else t_unix_s
        record = struct.pack(">Q", int(t * 1e6)) + packet
        if self._f is not None:
            self._f.write(record)
        elif self._held is not None:
            self._held.append(record)
        self.packets += 1

    def close(self) -> None:
        """Flush and close (an unattached writer drops what it held)."""
        if self._f is not None:
            self._f.close()
        self._held = None

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_tlog(path: Path) -> Iterator[tuple[float, object]]:
    """(unix time s, message) for every frame of a tlog; corrupt frames come as BAD_DATA messages."""
    p = Path(path)
    if not p.is_file():
        raise VehicleError(f"no such telemetry log: {p}")
    try:
        conn = mavutil.mavlink_connection(str(p), robust_parsing=True, dialect="common")
    except Exception as e:
        raise VehicleError(f"cannot open telemetry log {p}: {e}") from None
    try:
        while True:
            try:
                msg = conn.recv_msg()
            except Exception:  # pymavlink can raise on a frame it cannot unpack
                continue
            if msg is None:
                return
            yield getattr(msg, "_timestamp", 0.0), msg
    finally:
        conn.close()


@dataclass(frozen=True)
class ReplaySummary:
    """What a replay saw."""

    packets: int
    bad_frames: int
    duration_s: float
    fleet: FleetTelemetry


async def replay(path: Path, fleet: FleetTelemetry | None = None, real_time: bool = False, speed: float = 1.0) -> ReplaySummary:
    """Feed a tlog into a :class:`FleetTelemetry`, as fast as possible or in real time (x ``speed``)."""
    fleet = FleetTelemetry() if fleet is None else fleet
    packets, first, last = 0, None, None
    wall0 = time.monotonic()
    for t, msg in read_tlog(path):
        if first is None:
            first = t
        last = t
        if real_time:
            due = wall0 + (t - first) / speed
            delay = due - time.monotonic()
            if delay > 0:
                await asyncio.sleep(delay)
        elif packets % 2000 == 0:
            await asyncio.sleep(0)  # let other tasks run during a long replay
        packets += 1
        fleet.update(msg, t)
    return ReplaySummary(packets, fleet.bad_frames, (last - first) if first is not None else 0.0, fleet)
