"""What the service publishes about a vehicle: its state as a JSON-ready dict, and the events between two
looks at it (connection lost and back, mode changes, texts)."""

from __future__ import annotations

import math

from gcs.protocol.px4 import LandedState
from gcs.vehicles.link import VehicleLink


#: A vehicle is one of the fleet once its positions have come for this long (and at least
#: ``LISTED_AFTER_POSITIONS`` of them): one packet with a new system id, forged or stray, invents none.
LISTED_AFTER_S = 2.0
LISTED_AFTER_POSITIONS = 3


def is_established(link: VehicleLink) -> bool:
    """Whether the service lists, publishes and commands this vehicle: heard with valid positions for
    ``LISTED_AFTER_S`` (on a signed link only signed packets reach it); once listed, it stays listed."""
    t = link.telemetry
    return (t.positions_heard >= LISTED_AFTER_POSITIONS and t.first_position_t_s is not None
            and t.position_t_s - t.first_position_t_s >= LISTED_AFTER_S)


def _num(v, nd: int = 7):
    return None if v is None or not math.isfinite(v) else round(float(v), nd)


def vehicle_state(link: VehicleLink) -> dict:
    """One vehicle's state now (None for what it has not said yet); ``position_rx_unix_s``: when the
    position in it arrived from the vehicle (wall clock), for a subscriber's end-to-end latency."""
    import time

    t = link.telemetry
    mode = t.mode
    p = t.position
    v = t.velocity_ned_mps
    return {
        "sysid": link.system_id,
        "connected": link.connected,
        "armed": t.armed,
        "mode": mode.name if mode is not None else None,
        "landed": t.landed_state.name if isinstance(t.landed_state, LandedState) else None,
        "lat_deg": _num(p.lat_deg) if p else None,
        "lon_deg": _num(p.lon_deg) if p else None,
        "alt_amsl_m": _num(p.alt_amsl_m, 2) if p else None,
        "alt_rel_m": _num(t.alt_rel_m, 2),
        "velocity_ned_mps": [_num(x, 2) for x in v] if v else None,
        "battery_remaining": _num(t.battery_remaining, 3),
        "heartbeat_age_s": _num(link.heartbeat_age_s(), 2),
        "position_rx_unix_s": (_num(time.time() - (link.now() - t.position_t_s), 4)
                               if t.position_t_s is not None else None),
    }


class EventWatch:
    """The events of one vehicle since the last look."""

    def __init__(self) -> None:
        self.connected: bool | None = None
        self.mode_t_s = -math.inf
        self.texts_seen = 0

    def events(self, link: VehicleLink) -> list[dict]:
        """New events: ``{"kind": "link" | "mode" | "text", ...}``."""
        out = []
        t = link.telemetry
        if link.connected != self.connected:  # first heard, lost, or back
            out.append({"kind": "link", "connected": link.connected})
            self.connected = link.connected
        for ch in t.mode_changes:  # a bounded list: new ones by time, not by count
            if ch.t_s > self.mode_t_s:
                out.append({"kind": "mode", "mode": ch.name, "armed": ch.armed})
                self.mode_t_s = ch.t_s
        fresh = min(t.texts_received - self.texts_seen, len(t.statustexts))
        for _, severity, text in t.statustexts[len(t.statustexts) - fresh:] if fresh > 0 else []:
            out.append({"kind": "text", "severity": severity, "text": text})
        self.texts_seen = t.texts_received
        return out
