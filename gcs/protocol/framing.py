"""MAVLink over UDP datagrams, as both ends of a link (the GCS and the simulator) frame it."""

from __future__ import annotations

from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.signing import signing_timestamp_now


def new_parser(system_id: int = 0, component_id: int = 0) -> M.MAVLink:
    """A robust MAVLink 2 parser/encoder for one peer."""
    mav = M.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True
    return mav


def encode(mav: M.MAVLink, msg) -> bytes:
    """``msg`` as one frame from ``mav``'s system and component, advancing its sequence number (signed,
    with a timestamp never behind the clock, when ``mav`` signs)."""
    if mav.signing.sign_outgoing:
        mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp_now())
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def parse_datagram(parser: M.MAVLink, data: bytes) -> tuple[list, int]:
    """(good messages, bad frames) of one datagram.

    A datagram holds whole frames, so the parser starts empty: a truncated frame left over from
    the previous datagram counts as bad and cannot swallow this one.
    """
    bad = 1 if parser.buf_len() > 0 else 0
    parser.buf, parser.buf_index, parser.expected_length, parser.have_prefix_error = \
        bytearray(), 0, M.HEADER_LEN_V1 + 2, False
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # pymavlink raises on some malformed frames even when robust
        return [], bad + 1
    good = [m for m in msgs if m.get_type() != "BAD_DATA"]
    return good, bad + len(msgs) - len(good)
