"""The vehicles' reported positions out of a ``.tlog``, fast: only GLOBAL_POSITION_INT frames are decoded.

A hundred vehicles' flight writes hundreds of megabytes of log; decoding every frame with pymavlink takes
minutes where the flown map needs one message type. Each record's frame is measured from its header and
skipped unless it is a GLOBAL_POSITION_INT, which pymavlink then decodes (its CRC checked, a bad one
dropped). A log whose records do not line up (a torn or foreign file) is read by the full reader instead,
which resynchronises on every byte.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs.protocol.framing import new_parser
from gcs.protocol.px4 import MAVLINK as M
from gcs.vehicles.errors import VehicleError
from gcs.vehicles.tlog import read_tlog

_STAMP = 8  # each record: an 8-byte timestamp, then one frame
_V1, _V2 = 0xFE, 0xFD
_POSITION = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


def _add(found: dict[int, list], m) -> None:
    """One GLOBAL_POSITION_INT into its system's rows (lat_deg, lon_deg, alt_amsl_m)."""
    found.setdefault(m.get_srcSystem(), []).append((m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0))


class _Misaligned(Exception):
    """The records do not line up: the file is not a clean tlog."""


def _scan(data: bytes) -> dict[int, list]:
    parser = new_parser()
    out: dict[int, list] = {}
    i, n = 0, len(data)
    while i < n:
        f = i + _STAMP
        if f + 8 > n:
            raise _Misaligned
        magic = data[f]
        if magic == _V2:
            length = 12 + data[f + 1] + (13 if data[f + 2] & 1 else 0)
            msg_id = data[f + 7] | data[f + 8] << 8 | data[f + 9] << 16
        elif magic == _V1:
            length, msg_id = 8 + data[f + 1], data[f + 5]
        else:
            raise _Misaligned
        if f + length > n:
            raise _Misaligned
        if msg_id == _POSITION:
            try:
                m = parser.decode(bytearray(data[f:f + length]))
            except Exception:  # a bad CRC or a payload that does not unpack: dropped, as the full reader does
                m = None
            if m is not None and m.get_type() == "GLOBAL_POSITION_INT":
                _add(out, m)
        i = f + length
    return out


def tlog_positions(tlog: Path) -> dict[int, np.ndarray]:
    """GLOBAL_POSITION_INT of each system id in a tlog, in the log's order: ``(N, 3)`` lat_deg, lon_deg,
    alt_amsl_m (the same as every frame read by :func:`gcs.vehicles.tlog.read_tlog`)."""
    p = Path(tlog)
    if not p.is_file():
        raise VehicleError(f"no such telemetry log: {p}")
    try:
        found = _scan(p.read_bytes())
    except _Misaligned:
        found = {}
        for _, msg in read_tlog(p):
            if msg.get_type() == "GLOBAL_POSITION_INT":
                _add(found, msg)
    return {k: np.array(v) for k, v in sorted(found.items())}
