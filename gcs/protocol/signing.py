"""MAVLink 2 message signing, as both ends of a link (the GCS and the simulator) do it.

A :class:`SigningKey` is 32 secret bytes, read from a file or an environment variable (never the
command line, never a log: its ``repr`` and :attr:`SigningKey.key_id` show a hash, not the key).
A :class:`SigningState` holds what one end knows: its key, its own timestamp, and the last timestamp
of every incoming stream (link id, system, component), shared by every parser of that end, so a
packet replayed from another address is a replay too.

An incoming signed packet is accepted only when its signature verifies, and only then is its
timestamp recorded (pymavlink 2.4.50 records the timestamp first, so a forged packet with a future
timestamp locks the real stream out); it must be newer than its stream's last and not more than a
minute behind this end's clock. Unsigned packets are refused (RADIO_STATUS excepted: a radio modem
cannot sign, as the MAVLink guide allows). Each refusal is counted by its reason.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from gcs.errors import GcsError
from gcs.protocol.counters import LinkCounters
from gcs.protocol.px4 import MAVLINK as M

#: The environment variable a key may come from: 64 hexadecimal digits.
SIGNING_KEY_ENV = "FM2GCS_SIGNING_KEY"
#: MAVLink's signing epoch (2015-01-01 00:00:00 UTC) and its timestamp unit (10 microseconds).
SIGNING_EPOCH_UNIX_S = 1420070400
TICKS_PER_S = 100_000
#: A new or known stream more than this far behind this end's clock is refused (the guide's minute).
MAX_AGE_TICKS = 60 * TICKS_PER_S
#: What a vehicle's key is derived with (:meth:`SigningKey.for_vehicle`); changing it changes every key.
VEHICLE_KEY_LABEL = b"fm2gcs mavlink signing key of vehicle "
#: Unsigned messages accepted even with signing on.
UNSIGNED_ALLOWED = frozenset({M.MAVLINK_MSG_ID_RADIO_STATUS})


class SigningError(GcsError):
    """A signing key that cannot be read or used."""


@dataclass(frozen=True)
class SigningKey:
    """A 32-byte MAVLink 2 signing key."""

    secret: bytes = field(repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.secret, bytes) or len(self.secret) != 32:
            raise SigningError("a signing key is 32 bytes")
        if len(set(self.secret)) < 8:  # all zeros (MAVLink's "signing off" key), or a byte repeated: no secret
            raise SigningError("the signing key is not random (it repeats a few bytes; all zeros is MAVLink's "
                               "no-key): make one with os.urandom(32)")

    @property
    def key_id(self) -> str:
        """Eight hex digits of the key's SHA-256: names the key in logs without giving it away."""
        return hashlib.sha256(self.secret).hexdigest()[:8]

    def __repr__(self) -> str:
        return f"SigningKey(id {self.key_id})"

    def for_vehicle(self, system_id: int) -> "SigningKey":
        """Vehicle ``system_id``'s own key when this one is the fleet's secret: HMAC-SHA256 of the system id
        under it. Every vehicle holds a different key, so a packet signed for one is a bad signature to
        every other (a command for vehicle 1 cannot be replayed to vehicle 2); the ground station, holding
        the fleet's secret, derives each vehicle's key from the system id a packet names."""
        if not 1 <= system_id <= 255:
            raise SigningError(f"no vehicle key for system id {system_id}")
        return SigningKey(hmac.new(self.secret, VEHICLE_KEY_LABEL + bytes([system_id]), hashlib.sha256).digest())

    @classmethod
    def parse(cls, text_or_bytes: bytes, source: str) -> "SigningKey":
        """A key from 32 raw bytes or 64 hexadecimal digits (whitespace ignored); ``source`` names where it
        came from in the error."""
        raw = bytes(text_or_bytes)
        if len(raw) == 32:
            return cls(raw)
        text = b"".join(raw.split())
        try:
            key = bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != 32:
            raise SigningError(f"{source}: a signing key is 32 raw bytes or 64 hexadecimal digits")
        return cls(key)

    @classmethod
    def from_file(cls, path: Path | str) -> "SigningKey":
        """The key in a file (32 raw bytes or 64 hex digits)."""
        p = Path(path)
        try:
            data = p.read_bytes()
        except OSError as e:
            raise SigningError(f"cannot read the signing key file {p}: {e.strerror or e}") from None
        return cls.parse(data, str(p))

    @classmethod
    def from_env(cls, name: str = SIGNING_KEY_ENV) -> "SigningKey | None":
        """The key in environment variable ``name`` (64 hex digits), None when it is not set."""
        value = os.environ.get(name)
        return None if not value else cls.parse(value.encode("ascii", "replace"), f"${name}")


def signing_timestamp_now() -> int:
    """Now in MAVLink signing ticks (10 us since 2015-01-01 UTC)."""
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S)


class SigningState:
    """One end's signing: its key, the last timestamp of each incoming stream, and counters.

    A vehicle holds one key (``per_vehicle`` False: PX4's). A ground station holds the fleet's secret
    (``per_vehicle`` True): it checks a packet with the key of the system that sent it and signs what it
    sends with the key of the vehicle it goes to (:meth:`sign_for`)."""

    def __init__(self, key: SigningKey, counters: LinkCounters, link_id: int = 0,
                 streams: dict[tuple[int, int, int], int] | None = None, per_vehicle: bool = False) -> None:
        self.key = key
        self.counters = counters
        self.link_id = link_id
        self.per_vehicle = per_vehicle
        self._vehicle_keys: dict[int, SigningKey] = {}
        #: (link id, system, component) -> last accepted timestamp; pass one dict to share it between ends
        self.stream_timestamps: dict[tuple[int, int, int], int] = {} if streams is None else streams

    def key_of(self, system_id: int) -> SigningKey:
        """The key packets from or to ``system_id`` are signed with."""
        if not self.per_vehicle:
            return self.key
        key = self._vehicle_keys.get(system_id)
        if key is None:
            key = self._vehicle_keys[system_id] = self.key.for_vehicle(system_id)
        return key

    def sign_for(self, mav: M.MAVLink, system_id: int) -> None:
        """What ``mav`` sends next is signed with ``system_id``'s key."""
        mav.signing.secret_key = self.key_of(system_id).secret

    def attach(self, mav: M.MAVLink) -> None:
        """Make ``mav`` sign what it sends and check what it receives against this state."""
        mav.signing.secret_key = self.key.secret
        mav.signing.link_id = self.link_id
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp_now())
        mav.signing.allow_unsigned_callback = self._allow_unsigned
        mav.check_signature = lambda buf, sysid, compid: self.verify(buf, sysid, compid)

    @staticmethod
    def detach(mav: M.MAVLink) -> None:
        """Signing off for ``mav``: nothing signed, everything accepted (PX4 without a key)."""
        mav.signing.secret_key = None
        mav.signing.sign_outgoing = False
        mav.signing.allow_unsigned_callback = None
        mav.__dict__.pop("check_signature", None)

    def _allow_unsigned(self, mav, msg_id: int) -> bool:
        if msg_id in UNSIGNED_ALLOWED:
            return True
        self.counters.unsigned += 1
        return False

    def verify(self, msgbuf: bytearray, system_id: int, component_id: int) -> bool:
        """The signature first, then the timestamp (newer than its stream's, at most a minute old)."""
        if not 1 <= system_id <= 255:
            self.counters.bad_signature += 1
            return False
        h = hashlib.sha256()
        h.update(self.key_of(system_id).secret)
        h.update(msgbuf[:-6])
        if h.digest()[:6] != bytes(msgbuf[-6:]):
            self.counters.bad_signature += 1
            return False
        link_id = msgbuf[-13]
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (link_id, system_id, component_id)
        last = self.stream_timestamps.get(stream)
        if last is not None and stamp <= last:
            self.counters.replayed += 1
            return False
        if stamp + MAX_AGE_TICKS < signing_timestamp_now():
            self.counters.stale += 1
            return False
        if last is None and len(self.stream_timestamps) >= MAX_STREAMS:
            del self.stream_timestamps[next(iter(self.stream_timestamps))]
        self.stream_timestamps[stream] = stamp
        return True


#: Streams remembered (the oldest forgotten first); a forgotten stream still has to be within a minute.
MAX_STREAMS = 1024


def key_from_options(key_file: str | None) -> SigningKey | None:
    """The key a command runs with: ``--signing-key-file`` if given, else ``$FM2GCS_SIGNING_KEY``, else None."""
    if key_file:
        return SigningKey.from_file(key_file)
    return SigningKey.from_env()
