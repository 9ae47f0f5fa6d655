"""Hostile MAVLink frames, for testing both ends of a link: real frames (from telemetry logs) mutated
as a radio, a broken peer or an attacker would (bit flips, truncations, wrong lengths and CRCs,
unknown message ids, valid frames with hostile field values), reproducible from a seed."""

from __future__ import annotations

import math
import random
from collections.abc import Iterable, Iterator

from gcs.protocol.px4 import MAVLINK as M

#: Values that break code that trusts a field.
HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0, -0.0, 1e-45)
MUTATIONS = ("bit_flip", "truncate", "length", "crc", "unknown_id", "hostile_values", "garbage", "concatenate")


def corpus_from_messages(messages: Iterable, limit: int = 2000) -> list[bytes]:
    """Up to ``limit`` frames, one per message (MAVLink 2, re-encoded from decoded messages so that each
    is a valid frame of the common dialect), of as many message types as there are."""
    mav = M.MAVLink(None, 1, 1)
    by_type: dict[str, list[bytes]] = {}
    for msg in messages:
        kind = msg.get_type()
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN") or len(by_type.get(kind, ())) >= 50:
            continue
        try:
            frame = msg.pack(mav)
        except Exception:  # a message pymavlink decoded but cannot pack again: not a corpus frame
            continue
        by_type.setdefault(kind, []).append(frame)
    frames = [f for group in by_type.values() for f in group]
    return frames[:limit]


def command_frames() -> list[bytes]:
    """One valid frame of each command and message a ground station sends a vehicle (the vehicle side's
    whole input: commands, setpoints, the mission and parameter protocols, signing), to mutate."""
    mav = M.MAVLink(None, 255, 190)
    nan = math.nan
    msgs = [M.MAVLink_command_long_message(1, 1, c, 0, *p) for c, p in (
        (M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)), (M.MAV_CMD_NAV_TAKEOFF, (nan,) * 6 + (500.0,)),
        (M.MAV_CMD_NAV_LAND, (0, 0, 0, nan, nan, nan, nan)), (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, (0,) * 7),
        (M.MAV_CMD_DO_SET_MODE, (1, 4, 3, 0, 0, 0, 0)), (M.MAV_CMD_MISSION_START, (0, 0, 0, 0, 0, 0, 0)),
        (M.MAV_CMD_REQUEST_MESSAGE, (242, 0, 0, 0, 0, 0, 0)), (M.MAV_CMD_SET_MESSAGE_INTERVAL, (33, 100000, 0, 0, 0, 0, 0)),
        (M.MAV_CMD_GET_MESSAGE_INTERVAL, (33, 0, 0, 0, 0, 0, 0)), (M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, nan, 47.4, 8.5, 510)))]
    msgs += [
        M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, nan,
                                      473977420, 85455940, 510.0),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FC0, 1, 2, -10, 1, 0, 0,
                                                        0, 0, 0, 0, 0),
        M.MAVLink_set_position_target_global_int_message(0, 1, 1, M.MAV_FRAME_GLOBAL_INT, 0x0FF8, 473977420, 85455940,
                                                         500, 0, 0, 0, 0, 0, 0, 0, 0),
        M.MAVLink_mission_count_message(1, 1, 2, 0), M.MAVLink_mission_item_int_message(
            1, 1, 0, 6, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 2, 0, nan, 473977420, 85455940, 20),
        M.MAVLink_mission_item_message(1, 1, 1, 3, M.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, nan, 47.39, 8.54, 0),
        M.MAVLink_mission_request_list_message(1, 1, 0), M.MAVLink_mission_request_int_message(1, 1, 0, 0),
        M.MAVLink_mission_request_message(1, 1, 0, 0), M.MAVLink_mission_ack_message(1, 1, 0, 0),
        M.MAVLink_mission_clear_all_message(1, 1, 0), M.MAVLink_mission_set_current_message(1, 1, 0),
        M.MAVLink_param_request_read_message(1, 1, b"MPC_XY_CRUISE", -1), M.MAVLink_param_request_list_message(1, 1),
        M.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", 6.0, M.MAV_PARAM_TYPE_REAL32),
        M.MAVLink_ping_message(0, 1, 0, 0), M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
    ]
    return [m.pack(mav) for m in msgs]


def _hostile_values(frame: bytes, rng: random.Random) -> bytes:
    mav = M.MAVLink(None, rng.randrange(1, 256), rng.randrange(0, 256))
    try:
        msg = M.MAVLink(None).decode(bytearray(frame))
    except Exception:
        return frame
    for name, ftype in zip(msg.fieldnames, msg.fieldtypes):
        if rng.random() < 0.5:
            continue
        current = getattr(msg, name)
        if ftype in ("float", "double") and not isinstance(current, (list, tuple)):
            setattr(msg, name, rng.choice(HOSTILE_FLOATS))
        elif ftype == "char":
            setattr(msg, name, bytes(rng.randrange(0, 256) for _ in range(rng.randrange(0, 50))))
        elif not isinstance(current, (list, tuple, bytes, str)):
            bits = int("".join(c for c in ftype if c.isdigit()) or 8)
            signed = not ftype.startswith("uint")
            low, high = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
            setattr(msg, name, rng.choice((low, high, 0, -1 if signed else high, rng.randint(low, high))))
    try:
        return msg.pack(mav)
    except Exception:
        return frame


def mutate(frame: bytes, rng: random.Random, kind: str | None = None) -> bytes:
    """One hostile variant of ``frame`` (``kind`` one of :data:`MUTATIONS`, or chosen at random)."""
    kind = kind or rng.choice(MUTATIONS)
    b = bytearray(frame)
    if kind == "bit_flip":
        for _ in range(rng.randrange(1, 4)):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    elif kind == "truncate":
        b = b[:rng.randrange(1, len(b))]
    elif kind == "length" and len(b) > 1:
        b[1] = rng.randrange(256)
    elif kind == "crc" and len(b) > 4:
        b[-1] ^= 0xFF
    elif kind == "unknown_id" and len(b) > 9 and b[0] == 0xFD:
        b[7], b[8], b[9] = rng.randrange(256), rng.randrange(256), rng.randrange(256)
    elif kind == "hostile_values":
        b = bytearray(_hostile_values(frame, rng))
    elif kind == "garbage":
        b = bytearray(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
    elif kind == "concatenate":
        b = b + bytearray(frame[: rng.randrange(1, len(frame))])
    return bytes(b)


def hostile_frames(corpus: list[bytes], count: int, seed: int = 0) -> Iterator[bytes]:
    """``count`` mutated frames drawn from ``corpus`` (a quarter of them left valid: traffic that must
    still be handled among the rest)."""
    rng = random.Random(seed)
    for _ in range(count):
        frame = rng.choice(corpus)
        yield frame if rng.random() < 0.25 else mutate(frame, rng)
