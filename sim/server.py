"""Many simulated vehicles in one asyncio process, on PX4 SITL's ports (or any ports)."""

from __future__ import annotations

import asyncio
import logging
import math
import os
import time
from dataclasses import dataclass, replace

from gcs.protocol.geo import EnuFrame, GeoPoint, NedFrame
from gcs.protocol.px4 import MAVLINK as M
from gcs.protocol.px4 import (PX4_PARAM_RANGES, PX4_PARAMS, SITL_API_LOCAL_PORT_BASE, SITL_API_REMOTE_PORT_BASE,
                              SITL_GCS_LOCAL_PORT_BASE, SITL_GCS_REMOTE_PORT)
from gcs.protocol.signing import SigningKey
from gcs.protocol.tasks import cancel_and_wait
from sim.autopilot import Autopilot
from sim.endpoint import SimVehicle

logger = logging.getLogger(__name__)

#: How far (wall seconds) the physics loop may fall behind its pace before it stops trying to catch up
#: (then its simulated clock runs slower than asked, as PX4 SITL's lockstep clock does).
LAG_RESET_S = 0.25
#: PX4 SITL's default home.
DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 488.0)


@dataclass(frozen=True)
class VehiclePorts:
    """UDP ports of one vehicle (0 = let the OS choose a free one)."""

    gcs_local: int
    gcs_remote: int
    api_local: int | None
    api_remote: int | None


def sitl_ports(instance: int) -> VehiclePorts:
    """PX4 SITL's convention for instance ``i``."""
    return VehiclePorts(SITL_GCS_LOCAL_PORT_BASE + instance, SITL_GCS_REMOTE_PORT,
                        SITL_API_LOCAL_PORT_BASE + instance, SITL_API_REMOTE_PORT_BASE + instance)


@dataclass(frozen=True)
class SimConfig:
    """How to run the simulator.

    Attributes:
        homes: each vehicle's home.
        battery_s: seconds of flight on a full battery.
        origin_offset_ned_m: where each vehicle's EKF origin (GPS_GLOBAL_ORIGIN, the reference of its
            LOCAL_POSITION_NED) lies from its home, NED metres: PX4's differ too (measured 0.23 m in height).
        ports: each vehicle's ports.
        physics_hz: physics and stream tick rate, in simulated time (25 Hz: the kinematic model's steps of
            0.04 s move a vehicle at most 0.5 m; PX4's own loop is faster, its response is what is modelled;
            a quarter less CPU than 50 Hz, measured: 0.91 against 1.20 CPU-s per 5 s of 3 vehicles at 10x).
        speed: simulated seconds per wall second (PX4 SITL's speed factor).
        preflight_s: seconds after boot before pre-arm checks pass (PX4: about 3-4 s).
        host: address the sockets bind to and send to.
        terrain: ``(lat_deg, lon_deg) -> ground AMSL m`` under the vehicles (None: flat, at each home).
        signing_key: the fleet's MAVLink 2 signing secret: each vehicle holds its own key derived from it
            (:meth:`gcs.protocol.signing.SigningKey.for_vehicle`) from boot (PX4's key on its SD card, as
            ``fm2gcs signing setup`` gives it); None: no key until a SETUP_SIGNING sets one.
        params: ``(name, value)`` pairs set on every vehicle at boot (``fm2gcs sim --param``), checked as
            :meth:`Simulator.set_param` checks them.
    """

    homes: tuple[GeoPoint, ...]
    ports: tuple[VehiclePorts, ...]
    physics_hz: float = 25.0
    speed: float = 1.0
    preflight_s: float = 3.0
    host: str = "127.0.0.1"
    terrain: object = None
    origin_offset_ned_m: tuple[float, float, float] = (2.0, -1.5, 0.23)
    battery_s: float = 1500.0
    signing_key: SigningKey | None = None
    params: tuple[tuple[str, float], ...] = ()


#: How much lower `fm2gcs sim` runs than the processes beside it (os.nice increment): the vehicles' stand-in
#: yields the CPU to the ground station's stream and its planners on a shared machine; its lockstep clock
#: then runs slower, as PX4 SITL's does, and the ground station follows that clock.
SIM_NICE = 10


def yield_cpu_to_the_ground_station() -> None:
    """Lower this process's CPU priority by SIM_NICE (where the system allows)."""
    try:
        os.nice(SIM_NICE)
    except OSError:
        logger.info("could not lower the simulator's priority; it runs at the ground station's")


def line_of_homes(n: int, first: GeoPoint = DEFAULT_HOME, spacing_m: float = 5.0,
                  per_row: int | None = None) -> tuple[GeoPoint, ...]:
    """``n`` homes in a line east of ``first``, ``spacing_m`` apart (as PX4 SITL's multi-vehicle script);
    with ``per_row``, a field of rows of that many, each row ``spacing_m`` south of the one before."""
    f = EnuFrame(first)
    row = per_row or n
    return tuple(GeoPoint(*map(float, f.to_geodetic([(i % row) * spacing_m, -(i // row) * spacing_m, 0.0])))
                 for i in range(n))


class Simulator:
    """N vehicles and their physics loop; ``async with Simulator(cfg) as sim:`` opens the sockets."""

    def __init__(self, config: SimConfig) -> None:
        if len(config.homes) != len(config.ports) or not config.homes:
            raise ValueError("the simulator needs at least one vehicle, with one home and one set of ports each")
        if config.speed <= 0 or config.physics_hz <= 0:
            raise ValueError("speed and physics rate must be > 0")
        self.config = config
        self._sim_s = 0.0  # the simulated clock: advanced by the physics loop, tick by tick (lockstep)
        self.vehicles: list[SimVehicle] = []
        h = config.host
        for i, (home, ports) in enumerate(zip(config.homes, config.ports)):
            origin = GeoPoint(*map(float, NedFrame(home).to_geodetic(config.origin_offset_ned_m)))
            ap = Autopilot(i + 1, home, self.now(), preflight_s=config.preflight_s, terrain=config.terrain,
                           origin=origin)
            ap.battery = replace(ap.battery, capacity_s=config.battery_s)
            api_local = (h, ports.api_local) if ports.api_local is not None else None
            api_remote = (h, ports.api_remote) if ports.api_remote is not None else None
            vehicle = SimVehicle(ap, (h, ports.gcs_local), (h, ports.gcs_remote), api_local, api_remote, self.now)
            if config.signing_key is not None:
                vehicle.enable_signing(config.signing_key.for_vehicle(vehicle.ap.system_id))
            self.vehicles.append(vehicle)
        for name, value in config.params:
            self.set_param(name, value)
        self.ticks = 0
        self.late_ticks = 0
        self.tick_errors = 0
        self._task: asyncio.Task | None = None

    def now(self) -> float:
        """Simulated seconds since the simulator started: ticks x ``1 / physics_hz``, as PX4 SITL's
        lockstep clock. A simulator that cannot keep ``speed`` on a busy machine runs slower, and its
        vehicles' ``time_boot_ms`` say so; no motion is ever skipped."""
        return self._sim_s

    async def __aenter__(self) -> "Simulator":
        for v in self.vehicles:
            await v.open()
        self._task = asyncio.create_task(self.run(), name="sim-physics")
        return self

    async def __aexit__(self, *exc) -> None:
        await cancel_and_wait(self._task)
        for v in self.vehicles:
            v.close()

    def set_faults(self, vehicle_index: int, link: str = "gcs", **faults) -> None:
        """Change one vehicle's faults: of a link ("gcs", "api": loss, delay_s, duplicate, cut,
        cut_after_arming_s) or of the vehicle itself ("vehicle": deny_arm, no_climb)."""
        if not 0 <= vehicle_index < len(self.vehicles):
            raise ValueError(f"no vehicle {vehicle_index}: the simulator has {len(self.vehicles)} (counted from 0)")
        v = self.vehicles[vehicle_index]
        if link != "vehicle" and link not in v.links:
            raise ValueError(f"no link {link!r}: choose from {', '.join([*v.links, 'vehicle'])}")
        current = v.ap.faults if link == "vehicle" else v.links[link].faults
        for k, val in faults.items():
            if k not in type(current).__dataclass_fields__:
                raise ValueError(f"unknown fault {k!r}: choose from {', '.join(type(current).__dataclass_fields__)}")
            kind = type(getattr(current, k))
            value = float(val)
            share = k in ("loss", "duplicate")
            if not (math.isfinite(value) and value >= 0 and (value <= 1 or not share)):
                raise ValueError(f"fault {k} must be {'a share from 0 to 1' if share else 'a number >= 0'}, got {val}")
            setattr(current, k, kind(value))

    def set_param(self, name: str, value: float) -> None:
        """Set a parameter on every vehicle (as a user's PARAM_SET would); ValueError for a name the
        vehicles do not have or a value that is not a finite number."""
        if name not in PX4_PARAMS:
            raise ValueError(f"no parameter {name!r}: the simulated vehicles have {', '.join(sorted(PX4_PARAMS))}")
        low, high = PX4_PARAM_RANGES[name]
        if not (math.isfinite(value) and low <= value <= high):
            raise ValueError(f"parameter {name} must be a number from {low:g} to {high:g}, got {value}")
        for v in self.vehicles:
            kind = v.ap.params[name][1]
            v.ap.params[name] = (int(value) if kind != M.MAV_PARAM_TYPE_REAL32 else float(value), kind)

    async def run(self) -> None:
        """The physics loop: every vehicle ticks at ``physics_hz`` of simulated time, paced to
        ``speed`` x wall time when the machine allows, slower (never skipping) when it does not."""
        dt = 1.0 / self.config.physics_hz
        period = dt / self.config.speed
        next_wall = time.monotonic()
        slow_since, slow_sim_s, warned_at = None, 0.0, -math.inf
        while True:
            now = self._sim_s
            for v in self.vehicles:
                try:
                    v.tick(now, dt)
                except Exception as e:  # one vehicle's fault must not stop the others
                    self.tick_errors += 1
                    if self.tick_errors == 1:  # the first with its traceback; the count says how many more
                        logger.exception("vehicle %d tick failed: %s", v.ap.system_id, e)
            self.ticks += 1
            self._sim_s = self.ticks * dt
            next_wall += period
            wall = time.monotonic()
            delay = next_wall - wall
            if delay < 0:
                self.late_ticks += 1
                if delay < -LAG_RESET_S:  # behind: the clock slows rather than catching up in a burst
                    if slow_since is None:
                        slow_since, slow_sim_s = wall, self._sim_s
                    elif wall - slow_since > 5.0 and wall - warned_at > 30.0:
                        warned_at = wall
                        logger.warning("the simulator runs at %.1fx instead of %gx (the machine is busy); "
                                       "its clock, and so its vehicles' time_boot_ms, say so",
                                       (self._sim_s - slow_sim_s) / (wall - slow_since), self.config.speed)
                    next_wall = wall
                delay = 0
            elif delay > period / 2:
                slow_since = None
            await asyncio.sleep(delay)
