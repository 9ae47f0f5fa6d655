"""Connection strings, as pymavlink and MAVSDK write them: ``udpin://0.0.0.0:14550``, ``udpout:127.0.0.1:18570``."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from gcs.vehicles.errors import VehicleError


class LinkMode(Enum):
    """Whether the socket listens for vehicles or sends to one address."""

    LISTEN = "listen"
    SEND_TO = "send-to"


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection string: ``host``/``port`` to bind (LISTEN) or to send to (SEND_TO)."""

    mode: LinkMode
    host: str
    port: int

    def __str__(self) -> str:
        return f"{'udpin' if self.mode is LinkMode.LISTEN else 'udpout'}://{self.host}:{self.port}"


_LISTEN_SCHEMES = {"udp", "udpin"}
_SEND_SCHEMES = {"udpout"}


def parse_connection(text: str) -> ConnectionSpec:
    """Parse pymavlink (``udpin:0.0.0.0:14550``, ``udpout:127.0.0.1:18570``, ``udp:…``) or MAVSDK
    (``udp://:14540``, ``udpin://0.0.0.0:14540``, ``udpout://127.0.0.1:18570``) connection strings.

    ``udp`` listens, as it does in both libraries.
    """
    s = text.strip()
    if "://" in s:
        scheme, rest = s.split("://", 1)
    elif ":" in s:
        scheme, rest = s.split(":", 1)
    else:
        raise VehicleError(f"bad connection string {text!r}: expected e.g. udpin://0.0.0.0:14550 or udpout://127.0.0.1:18570")
    scheme = scheme.lower()
    if scheme not in _LISTEN_SCHEMES | _SEND_SCHEMES:
        raise VehicleError(f"bad connection string {text!r}: only UDP is supported (udp, udpin, udpout)")
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        host, port_text = "", rest
    try:
        port = int(port_text)
    except ValueError:
        raise VehicleError(f"bad connection string {text!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise VehicleError(f"bad connection string {text!r}: port {port} out of range")
    mode = LinkMode.LISTEN if scheme in _LISTEN_SCHEMES else LinkMode.SEND_TO
    if mode is LinkMode.SEND_TO and (not host or port == 0):
        raise VehicleError(f"bad connection string {text!r}: udpout needs a host and a port")
    return ConnectionSpec(mode, host or ("0.0.0.0" if mode is LinkMode.LISTEN else "127.0.0.1"), port)
