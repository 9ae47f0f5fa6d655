"""``fm2gcs sim``: PX4-like simulated vehicles on PX4 SITL's UDP ports (or the OS's), with faults and parameters."""

from __future__ import annotations

import argparse

from gcs.errors import GcsError


def cmd_sim(a: argparse.Namespace) -> int:
    """``fm2gcs sim``: run N PX4-like vehicles on PX4 SITL's ports until Ctrl-C."""
    import asyncio

    from sim.server import (DEFAULT_HOME, SimConfig, Simulator, VehiclePorts, line_of_homes, sitl_ports,
                            yield_cpu_to_the_ground_station)

    home = a.home or DEFAULT_HOME
    for option in ("gcs_port_base", "api_port_base", "api_remote_base"):
        base = getattr(a, option)
        if base and base + a.vehicles - 1 > 65535:
            raise GcsError(f"--{option.replace('_', '-')} {base}: {a.vehicles} vehicles would need ports up to "
                           f"{base + a.vehicles - 1}, past 65535")
    ports = []
    for i in range(a.vehicles):
        p = sitl_ports(i)
        ports.append(VehiclePorts(_nth_port(a.gcs_port_base, i, p.gcs_local), a.gcs_remote or p.gcs_remote,
                                  None if a.no_api_link else _nth_port(a.api_port_base, i, p.api_local),
                                  None if a.no_api_link else a.api_remote_base + i if a.api_remote_base else p.api_remote))
    from gcs.protocol.signing import key_from_options

    homes, terrain = line_of_homes(a.vehicles, home, a.spacing, a.per_row), None
    if a.dem:
        homes, terrain = _homes_on_dem(a.dem, homes)
    cfg = SimConfig(homes, tuple(ports), speed=a.speed, preflight_s=a.preflight_s, terrain=terrain,
                    battery_s=a.battery_s, signing_key=key_from_options(a.signing_key_file))

    yield_cpu_to_the_ground_station()

    async def run():
        async with Simulator(cfg) as sim:
            for spec in a.param or []:
                name, _, value = spec.partition("=")
                try:
                    sim.set_param(name.strip(), float(value))
                except ValueError as e:
                    raise GcsError(f"bad --param {spec!r}: {e}") from None
            for spec in a.fault or []:
                idx, link, kv = _fault_spec(spec)
                try:
                    sim.set_faults(idx, link, **kv)
                except ValueError as e:
                    raise GcsError(f"bad --fault {spec!r}: {e}") from None
            for v, p in zip(sim.vehicles, cfg.ports):
                api = "none" if p.api_remote is None else f"udp {v.local_port('api')} -> {p.api_remote}"
                print(f"vehicle {v.ap.system_id}: GCS link udp {v.local_port('gcs')} -> {p.gcs_remote}, API link {api}, "
                      f"home {v.ap.home.lat_deg:.6f},{v.ap.home.lon_deg:.6f},{v.ap.home.alt_amsl_m:.1f}", flush=True)
            print(f"{len(sim.vehicles)} vehicles running at {a.speed:g}x; Ctrl-C stops", flush=True)
            await asyncio.Event().wait()

    try:
        asyncio.run(run())
    except OSError as e:
        raise GcsError(f"cannot open the simulator's sockets: {e}") from None
    return 0


def _nth_port(base: int | None, i: int, sitl_default: int) -> int:
    """Vehicle ``i``'s listening port from a ``--*-port-base`` option: PX4 SITL's without one, counting up from
    the base, 0 (the OS chooses a free one when binding) for a base of 0."""
    if base is None:
        return sitl_default
    return base + i if base else 0


#: How far around its homes the simulator's world has the DEM's ground (beyond: flat, at the first home).
SIM_WORLD_M = 5000.0


def _homes_on_dem(dem_path: str, homes):
    """The homes put on the DEM's ground, and the DEM's ground as the simulator's world."""
    import numpy as np

    from gcs.maps.area import AreaSpec, bounds_lonlat
    from gcs.maps.dem import read_dem, terrain_of
    from gcs.protocol.geo import GeoPoint

    pts = tuple((h.lat_deg, h.lon_deg) for h in homes)
    dem = read_dem(dem_path, bounds_lonlat(AreaSpec(30.0, 0.0, points=pts, margin_m=SIM_WORLD_M / 2)), partial=True)
    ground = dem.sample_amsl_m(np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    if not np.isfinite(ground).all():
        raise GcsError(f"{dem_path}: the DEM does not cover the homes")
    placed = tuple(GeoPoint(h.lat_deg, h.lon_deg, float(g)) for h, g in zip(homes, ground))
    return placed, terrain_of(dem, placed[0].alt_amsl_m)


def _fault_spec(spec: str):
    """``I:WHERE:key=value,...``: vehicle index from 0; WHERE a link (gcs, api) or the vehicle itself."""
    words = {"true": 1.0, "yes": 1.0, "false": 0.0, "no": 0.0}
    try:
        idx, link, kvs = spec.split(":", 2)
        kv = {}
        for item in kvs.split(","):
            k, v = item.split("=")
            kv[k] = words[v.lower()] if v.lower() in words else float(v)  # ranges: Simulator.set_faults
        return int(idx), link, kv
    except ValueError:
        raise GcsError(f"bad --fault {spec!r}: expected I:LINK:loss=0.1,delay_s=0.2,duplicate=0.05,cut=0,"
                       f"cut_after_arming_s=30,cut_for_s=20 or I:vehicle:deny_arm=1,no_climb=1") from None
