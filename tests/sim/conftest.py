import socket

import pytest

from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts, line_of_homes


#: The test flights' vehicles descend at 3 m/s (PX4's defaults: 1.5; it allows up to 4): the simulator's ground
#: is flat at each home, as SITL's, so a landing at the goal comes down 280 m, 40 % of a test flight's time at
#: the defaults. The plans keep their own descent limit (1.5 m/s), and every landing wait follows the vehicle;
#: the demo, the benches and the tests of landing itself fly PX4's defaults.
FAST_DESCENT = (("MPC_Z_V_AUTO_DN", 3.0), ("MPC_Z_VEL_MAX_DN", 3.0))


def fast_descent_args() -> list[str]:
    """FAST_DESCENT as ``fm2gcs sim`` options."""
    return as_sim_args(FAST_DESCENT)


def offboard_loss_after_a_wall_second(speed: float) -> tuple[tuple[str, float], ...]:
    """COM_OF_LOSS_T for a simulator at ``speed``, for the flight tests that are not about offboard loss: PX4's
    1 s of the vehicles' time is 0.1 s of wall time at 10x, less than any real vehicle gives its ground station,
    and a machine running the suite beside stress-ng let one setpoint gap pass that (fly offboard, the simulator
    at 6.2x). Offboard loss itself: tests/sim/test_pymavlink_client.py and the cut-link endings."""
    return (("COM_OF_LOSS_T", 1.0 * speed),)


def as_sim_args(params: tuple[tuple[str, float], ...]) -> list[str]:
    """``(name, value)`` pairs as ``fm2gcs sim`` options."""
    return [a for name, value in params for a in ("--param", f"{name}={value:g}")]


def free_udp_port() -> int:
    """A UDP port the OS says is free on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sim_config(n=1, speed=1.0, preflight_s=0.3, api=True):
    ports = tuple(VehiclePorts(0, free_udp_port(), 0 if api else None, free_udp_port() if api else None)
                  for _ in range(n))
    return SimConfig(line_of_homes(n, DEFAULT_HOME, 5.0), ports, speed=speed, preflight_s=preflight_s)


@pytest.fixture
async def sim():
    async with Simulator(sim_config()) as s:
        yield s
