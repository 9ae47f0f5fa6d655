"""What the web page shows, kept from the bus: each fleet's vehicles (their latest state and a trail of
their last minutes), each fleet's trajectories (planned and flown), the flights' progress lines and
results, the ground and no-fly zones of its flight (:mod:`gcs.web.map_layer`), and whether the service and
the bus are up. Pure: messages in (:meth:`FleetView.on_message`),
a JSON-ready snapshot out (:meth:`FleetView.snapshot`), no sockets.

Every message is hostile until checked: a state with a field of the wrong type or a number that is not
finite is dropped and counted, never shown; every collection is bounded (vehicles per fleet, trail
points, trajectories and their points, progress lines), the excess dropped and counted.
"""

from __future__ import annotations

import json
import math
from collections import Counter, deque
from dataclasses import dataclass, field

from gcs.web.map_layer import checked_map, ground_under

#: Bounds on what is kept (a page draws all of it at every frame).
MAX_VEHICLES = 255
TRAIL_S = 300.0
TRAIL_POINTS = 600
MAX_TRAJECTORIES = 200
MAX_TRAJECTORY_POINTS = 2000  # a longer trajectory is thinned to this many points
MAX_PROGRESS_LINES = 30
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024
#: A trail grows only when its vehicle has moved this far (one standing still adds nothing).
TRAIL_STEP_M = 0.5

_NUMBERS = {"lat_deg": 90.0, "lon_deg": 180.0, "alt_amsl_m": 20_000.0, "alt_rel_m": 20_000.0,
            "battery_remaining": 1.0, "heartbeat_age_s": 1e9, "position_rx_unix_s": 1e11}


def _finite(v, bound: float) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError("not a number")
    if not math.isfinite(v) or abs(v) > bound:
        raise ValueError("out of range")
    return float(v)


def checked_state(doc) -> dict:
    """The fields of a vehicle state the page shows, checked (ValueError on any bad one)."""
    if not isinstance(doc, dict):
        raise ValueError("not an object")
    sysid = doc.get("sysid")
    if isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255:
        raise ValueError("bad sysid")
    out: dict = {"sysid": sysid}
    for name, bound in _NUMBERS.items():
        v = doc.get(name)
        out[name] = None if v is None else _finite(v, bound)
    for name in ("mode", "landed"):
        v = doc.get(name)
        if v is not None and not (isinstance(v, str) and len(v) <= 32 and v.isprintable()):
            raise ValueError(f"bad {name}")
        out[name] = v
    for name in ("armed", "connected"):
        v = doc.get(name)
        if v is not None and not isinstance(v, bool):
            raise ValueError(f"bad {name}")
        out[name] = v
    vel = doc.get("velocity_ned_mps")
    if vel is not None:
        if not (isinstance(vel, list) and len(vel) == 3):
            raise ValueError("bad velocity")
        vel = [_finite(x, 1000.0) for x in vel]
    out["velocity_ned_mps"] = vel
    return out


def _with_agl(state: dict, checked: dict | None) -> dict:
    """The state with ``agl_m``: its height above the flight's ground where the map holds it (else None:
    the page shows the height above its home)."""
    agl = None
    if checked is not None and None not in (state.get("lat_deg"), state.get("lon_deg"), state.get("alt_amsl_m")):
        ground = ground_under(checked, state["lat_deg"], state["lon_deg"])
        agl = None if ground is None else round(state["alt_amsl_m"] - ground, 1)
    return {**state, "agl_m": agl}


def _moved_m(point: tuple[float, float, float], state: dict) -> float:
    """Horizontal metres between a trail point ``(t, lat, lon)`` and a state (equirectangular: small steps)."""
    _, lat, lon = point
    return math.hypot((state["lat_deg"] - lat) * 110_540.0,
                      (state["lon_deg"] - lon) * 111_320.0 * math.cos(math.radians(lat)))


def _thinned(points: list, at_most: int) -> list:
    if len(points) <= at_most:
        return points
    step = math.ceil(len(points) / at_most)
    return points[::step] + ([points[-1]] if (len(points) - 1) % step else [])


def checked_trajectory(doc) -> tuple[list[float], list[list[float]]]:
    """``(t_unix_s, lla)`` of a trajectory message, checked and thinned (ValueError on a bad one)."""
    if not isinstance(doc, dict):
        raise ValueError("not an object")
    t, lla = doc.get("t_unix_s"), doc.get("lla")
    if not (isinstance(t, list) and isinstance(lla, list) and 2 <= len(t) == len(lla) <= 200_000):
        raise ValueError("bad lengths")
    pts = []
    for p in lla:
        if not (isinstance(p, list) and len(p) == 3):
            raise ValueError("bad point")
        pts.append([_finite(p[0], 90.0), _finite(p[1], 180.0), _finite(p[2], 20_000.0)])
    times = [_finite(v, 1e11) for v in t]
    keep = _thinned(list(range(len(pts))), MAX_TRAJECTORY_POINTS)
    return [times[k] for k in keep], [pts[k] for k in keep]


@dataclass
class _Fleet:
    vehicles: dict[int, dict] = field(default_factory=dict)
    trails: dict[int, deque] = field(default_factory=dict)
    progress: deque = field(default_factory=lambda: deque(maxlen=MAX_PROGRESS_LINES))
    results: dict[str, dict] = field(default_factory=dict)
    service_online: bool | None = None
    commands: bool = False  # whether this login's requests reach a service that takes commands
    map: dict | None = None  # the flight's ground and zones (gcs.web.map_layer.checked_map)
    map_version: int = 0     # grows with each map: the page fetches the hillshade again


class FleetView:
    """The fleets the page shows (``fleets``: the ones this web server watches; other fleets' trajectories
    are kept too, in their own colour on the page)."""

    def __init__(self, fleets: list[str]) -> None:
        self.fleets = {name: _Fleet() for name in fleets}
        self.trajectories: dict[str, dict] = {}  # "fleet/id" -> {"fleet", "id", "t", "lla"}
        self.bus_online = False
        self.counters: Counter = Counter()
        self.version = 0  # grows with every change shown: the page is sent a snapshot only when it grew

    def on_message(self, topic: str, payload: bytes, now_s: float) -> None:
        """One message off the bus (``now_s``: wall clock, for the trails' age)."""
        parts = topic.split("/")
        if len(parts) < 3 or parts[0] != "fm2gcs" or len(payload) > MAX_PAYLOAD_BYTES:
            self.counters["dropped"] += 1
            return
        fleet, kind = parts[1], parts[2]
        try:
            if kind == "trajectories" and len(parts) == 4:
                self._trajectory(fleet, parts[3], payload)
            elif fleet in self.fleets:
                self._own(self.fleets[fleet], parts[2:], payload, now_s)
            else:
                self.counters["dropped"] += 1
                return
        except (ValueError, UnicodeDecodeError, RecursionError):
            self.counters["dropped"] += 1
            return
        self.version += 1

    def set_commands(self, fleet: str, may: bool) -> None:
        """Whether the page's buttons for ``fleet`` work (its service answered this login and takes commands)."""
        f = self.fleets.get(fleet)
        if f is not None and f.commands != may:
            f.commands = may
            self.version += 1

    def _trajectory(self, fleet: str, plan_id: str, payload: bytes) -> None:
        key = f"{fleet}/{plan_id}"
        if not payload:  # cleared: its flight is over
            self.trajectories.pop(key, None)
            return
        if key not in self.trajectories and len(self.trajectories) >= MAX_TRAJECTORIES:
            raise ValueError("too many trajectories")
        t, lla = checked_trajectory(json.loads(payload))
        self.trajectories[key] = {"fleet": fleet, "id": plan_id, "t": t, "lla": lla}

    def _own(self, f: _Fleet, path: list[str], payload: bytes, now_s: float) -> None:
        if path == ["service", "status"]:
            f.service_online = json.loads(payload).get("status") == "online"
        elif path == ["map"]:
            f.map = checked_map(json.loads(payload)) if payload else None
            f.map_version += 1
        elif len(path) == 3 and path[0] == "vehicles" and path[2] == "state":
            state = checked_state(json.loads(payload))
            if str(state["sysid"]) != path[1]:
                raise ValueError("state of another vehicle")
            if state["sysid"] not in f.vehicles and len(f.vehicles) >= MAX_VEHICLES:
                raise ValueError("too many vehicles")
            f.vehicles[state["sysid"]] = {**state, "rx_unix_s": now_s}
            trail = f.trails.setdefault(state["sysid"], deque(maxlen=TRAIL_POINTS))
            if state["lat_deg"] is not None and (not trail or (now_s - trail[-1][0] >= TRAIL_S / TRAIL_POINTS
                                                               and _moved_m(trail[-1], state) >= TRAIL_STEP_M)):
                trail.append((now_s, state["lat_deg"], state["lon_deg"]))
            while trail and trail[0][0] < now_s - TRAIL_S:
                trail.popleft()
        elif len(path) == 3 and path[0] == "flights" and path[2] in ("progress", "result"):
            doc = json.loads(payload)
            detail = doc.get("detail") if isinstance(doc, dict) else None
            if not isinstance(detail, str):
                raise ValueError("no detail")
            line = {"flight": path[1][:80], "status": str(doc.get("status"))[:16], "detail": detail[:300]}
            if path[2] == "progress":
                f.progress.append(line)
            elif path[1] in f.results or len(f.results) < MAX_PROGRESS_LINES:
                f.results[path[1]] = line
        else:
            raise ValueError("not shown")

    def snapshot(self) -> dict:
        """Everything the page draws, JSON-ready."""
        return {
            "version": self.version,
            "bus_online": self.bus_online,
            "fleets": {name: {"service_online": f.service_online, "commands": f.commands,
                              "vehicles": [_with_agl(f.vehicles[k], f.map) for k in sorted(f.vehicles)],
                              "trails": {str(k): [[lat, lon] for _, lat, lon in tr] for k, tr in f.trails.items()},
                              "progress": list(f.progress), "results": list(f.results.values()),
                              "map": None if f.map is None else {
                                  "version": f.map_version, "flight": f.map["flight"],
                                  "bounds_deg": f.map["bounds_deg"], "zones": f.map["zones"]}}
                       for name, f in self.fleets.items()},
            "trajectories": list(self.trajectories.values()),
            "counters": dict(self.counters),
        }
