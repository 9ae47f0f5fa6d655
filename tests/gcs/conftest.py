"""A simulator whose vehicles all send their GCS link to one port the test's MavlinkSocket listens on."""

import re

import pytest

from gcs.vehicles import commands
from gcs.vehicles.link import MavlinkSocket
from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts, line_of_homes
from tests.processes import Started, fm2gcs
from tests.sim.conftest import free_udp_port


def shared_port_config(n: int, gcs_port: int, speed: float = 4.0, preflight_s: float = 0.2) -> SimConfig:
    """``n`` vehicles 5 m apart, each GCS link sending to ``gcs_port`` (as PX4 SITL instances all send to 14550)."""
    ports = tuple(VehiclePorts(0, gcs_port, None, None) for _ in range(n))
    return SimConfig(line_of_homes(n, DEFAULT_HOME, 5.0), ports, speed=speed, preflight_s=preflight_s)


@pytest.fixture
async def gcs_and_sim():
    """(MavlinkSocket, Simulator, first VehicleLink) for one vehicle at 4x speed."""
    port = free_udp_port()
    async with Simulator(shared_port_config(1, port)) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        link = await sock.vehicle(1, timeout_s=5.0)
        await commands.wait_ready(link, 5.0)
        yield sock, sim, link


def sim_process(*args: str) -> Started:
    """``fm2gcs sim ARGS`` in its own process, returned once it says it is running (60 s at most: its imports
    take seconds on a CI machine whose two cores fly two tests)."""
    proc = fm2gcs("sim", *args)
    proc.started("running", 60, "simulator")
    return proc


def sim_listen_ports(proc: Started, link: str = "GCS") -> list[int]:
    """The UDP ports the ``fm2gcs sim`` in ``proc`` listens on for ``link`` ("GCS" or "API"), vehicle by
    vehicle, read from the lines it printed (the ports the OS chose when it was given a port base of 0)."""
    return [int(m.group(1)) for m in re.finditer(rf"^vehicle \d+: .*?{link} link udp (\d+) ->", proc.stdout_text, re.M)]
