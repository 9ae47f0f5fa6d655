import socket

import pytest

from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts, line_of_homes


def free_udp_port() -> int:
    """A UDP port the OS says is free on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sim_config(n=1, speed=1.0, preflight_s=0.3, api=True):
    ports = tuple(VehiclePorts(free_udp_port(), free_udp_port(), free_udp_port() if api else None,
                               free_udp_port() if api else None) for _ in range(n))
    return SimConfig(line_of_homes(n, DEFAULT_HOME, 5.0), ports, speed=speed, preflight_s=preflight_s)


@pytest.fixture
async def sim():
    async with Simulator(sim_config()) as s:
        yield s
