"""The vehicles' clock from their time_boot_ms (gcs.vehicles.clock), on vehicles whose clocks are given."""

from dataclasses import dataclass, field

from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.vehicles.clock import EXTRAPOLATE_MAX_S, MAX_RATE_OVER_NOMINAL, VehicleClock
from gcs.vehicles.telemetry import VehicleTelemetry


class Wall:
    """A wall clock the test moves."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@dataclass
class FakeLink:
    system_id: int
    telemetry: VehicleTelemetry = None
    connected: bool = True
    rate: float = 1.0          # vehicle seconds per wall second
    boot0_s: float = 50.0
    heard: list = field(default_factory=list)

    def __post_init__(self):
        self.telemetry = VehicleTelemetry(self.system_id)

    def tell(self, wall_s: float, boot_s: float | None = None) -> None:
        """The vehicle's latest timed message arrives at ``wall_s``."""
        b = self.boot0_s + (wall_s - 100.0) * self.rate if boot_s is None else boot_s
        self.telemetry._boot(int(b * 1000), wall_s)


def run(wall: Wall, links, clock: VehicleClock, seconds: float, step_s: float = 0.05) -> None:
    for _ in range(int(round(seconds / step_s))):
        wall.t += step_s
        for l in links:
            l.tell(wall.t)
        clock.now()


def test_a_fleet_at_its_nominal_scale_keeps_wall_time():
    wall, links = Wall(), [FakeLink(i, rate=6.0) for i in (1, 2, 3)]
    for l in links:
        l.tell(wall.t)
    clock = VehicleClock(links, 6.0, wall)
    run(wall, links, clock, 10.0)
    assert abs(clock.now() - wall.t) < 0.05
    assert abs(clock.measured_scale() - 6.0) < 0.05


def test_a_slow_simulator_slows_the_clock_to_its_pace():
    wall, links = Wall(), [FakeLink(i, rate=2.5) for i in (1, 2, 3)]  # asked 6x, runs 2.5x
    for l in links:
        l.tell(wall.t)
    clock = VehicleClock(links, 6.0, wall)
    run(wall, links, clock, 20.0)
    assert abs(clock.vehicle_elapsed_s() - 50.0) < 6.0 * 0.05 + 0.01  # within one message gap
    assert abs(clock.measured_scale() - 2.5) < 0.05


def test_the_median_vehicle_counts_and_a_lost_one_does_not():
    wall = Wall()
    links = [FakeLink(1, rate=1.0), FakeLink(2, rate=1.0), FakeLink(3, rate=1.0, boot0_s=7.0)]
    for l in links:
        l.tell(wall.t)
    clock = VehicleClock(links, 1.0, wall)
    links[2].rate = 0.0  # frozen clock, still "connected": outvoted by the median
    run(wall, links, clock, 5.0)
    assert abs(clock.vehicle_elapsed_s() - 5.0) < 0.01
    links[0].connected = links[1].connected = False  # only the frozen one left: it is what the fleet says
    before = clock.vehicle_elapsed_s()
    run(wall, links, clock, 2.0)
    assert clock.vehicle_elapsed_s() - before < 0.2


def test_none_heard_runs_on_at_the_nominal_scale():
    wall, links = Wall(), [FakeLink(1)]
    clock = VehicleClock(links, 4.0, wall)
    wall.t += 3.0
    assert abs(clock.vehicle_elapsed_s() - 12.0) < 1e-9


def test_a_reboot_continues_from_the_fleets_time():
    wall, links = Wall(), [FakeLink(1, boot0_s=500.0)]
    links[0].tell(wall.t)
    clock = VehicleClock(links, 1.0, wall)
    run(wall, links, clock, 3.0)
    links[0].boot0_s = -103.0 + 0.0  # boot time restarts near 0
    run(wall, links, clock, 2.0)
    assert clock.reboots == 1
    assert 4.5 < clock.vehicle_elapsed_s() < 5.5


def test_a_clock_jumping_ahead_cannot_rush_the_flight():
    wall, links = Wall(), [FakeLink(1)]
    links[0].tell(wall.t)
    clock = VehicleClock(links, 1.0, wall)
    wall.t += 1.0
    links[0].tell(wall.t, boot_s=1e6)  # a hostile or broken time_boot_ms
    assert clock.vehicle_elapsed_s() <= 1.0 * MAX_RATE_OVER_NOMINAL + 1e-9


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 2.0), st.floats(0.0, 4e6)), min_size=1, max_size=60))
def test_the_clock_never_goes_back_whatever_the_vehicles_say(steps):
    wall, links = Wall(), [FakeLink(1), FakeLink(2)]
    clock = VehicleClock(links, 3.0, wall)
    last = clock.now()
    for dt, boot in steps:
        wall.t += dt
        links[int(boot) % 2].tell(wall.t, boot_s=boot)
        now = clock.now()
        assert now >= last
        assert now - last <= dt * MAX_RATE_OVER_NOMINAL + 1e-9
        last = now


def test_a_stalling_simulator_stops_the_clock_instead_of_letting_it_run_ahead():
    """Seen on a loaded machine: a simulator at 6x dropped to 0.3x, its messages 0.45 s apart; run on at the
    nominal scale between them the clock was seconds ahead of the vehicles within one gap."""
    wall, links = Wall(), [FakeLink(i, rate=6.0) for i in (1, 2, 3)]
    for l in links:
        l.tell(wall.t)
    clock = VehicleClock(links, 12.0, wall)
    run(wall, links, clock, 5.0)  # 6x, as told
    for l in links:
        l.boot0_s, l.rate = l.boot0_s + (wall.t - 100.0) * (6.0 - 0.3), 0.3
    for _ in range(12):  # 0.3x, a message each 0.45 s; the clock read every 0.05 s between them
        for _ in range(9):
            wall.t += 0.05
            clock.now()
        for l in links:
            l.tell(wall.t)
        truth = links[0].boot0_s + (wall.t - 100.0) * 0.3 - 50.0
        assert clock.vehicle_elapsed_s() - truth < 6.0 * EXTRAPOLATE_MAX_S + 0.3, (clock.vehicle_elapsed_s(), truth)
    assert abs(clock.vehicle_elapsed_s() - truth) < 0.5


def test_a_slowed_vehicle_still_heard_is_not_a_lost_link_but_a_silent_one_is():
    """PX4 and QGroundControl call a link lost after 3 s without a heartbeat; a lockstep simulator at 0.3x
    sends its 1 Hz heartbeat every 3.3 s of wall time while its positions still come."""
    from gcs.vehicles.link import LINK_LOSS_S, VehicleLink

    class Sock:
        t = 100.0

        def now(self):
            return self.t

    sock = Sock()
    link = VehicleLink(sock, 1, ("127.0.0.1", 1))
    t = link.telemetry
    t.boot_s, t.boot_t_s = 20.0, 100.0
    t.heartbeat_t_s, t.heartbeat_boot_s = 100.0, 20.0
    for _ in range(33):  # 3.3 s of wall time, 1 s of the vehicle's: positions every 0.1 s
        sock.t += 0.1
        t.boot_s, t.boot_t_s = t.boot_s + 0.03, sock.t
    assert link.heartbeat_age_s() > LINK_LOSS_S and not link.silent_for(LINK_LOSS_S)
    for _ in range(100):  # its clock runs on past 3 s without a heartbeat: lost
        sock.t += 0.1
        t.boot_s, t.boot_t_s = t.boot_s + 0.03, sock.t
    assert link.silent_for(LINK_LOSS_S)
    t.heartbeat_t_s, t.heartbeat_boot_s = sock.t, t.boot_s
    sock.t += LINK_LOSS_S + 0.1  # nothing at all for 3 s: lost
    assert link.silent_for(LINK_LOSS_S)


def test_at_12x_a_stall_lets_the_clock_run_on_a_third_of_a_vehicle_second_at_most():
    """CI, the Zurich flight on a busy machine: a simulator at 12x that stalls, run on for a quarter of a wall
    second at its rate, was 3 s of its own time ahead (vehicle 2 then 45.8 m off its trajectory)."""
    from gcs.vehicles.clock import EXTRAPOLATE_MAX_VEHICLE_S

    wall, links = Wall(), [FakeLink(i, rate=12.0) for i in (1, 2, 3)]
    for l in links:
        l.tell(wall.t)
    clock = VehicleClock(links, 12.0, wall)
    run(wall, links, clock, 2.0, step_s=0.01)  # 12x, a message every 10 ms
    told = clock.vehicle_elapsed_s()
    for _ in range(30):  # then nothing for 0.3 s of wall time
        wall.t += 0.01
        clock.now()
    assert 0.0 < clock.vehicle_elapsed_s() - told <= EXTRAPOLATE_MAX_VEHICLE_S + 1e-9


def test_a_position_is_placed_on_the_clock_by_the_vehicles_own_time():
    wall, links = Wall(), [FakeLink(i, rate=6.0) for i in (1, 2)]
    for l in links:
        l.tell(wall.t)
    clock = VehicleClock(links, 12.0, wall)
    run(wall, links, clock, 1.0)
    measured = links[0].boot0_s + 0.5 * 6.0  # a position the vehicle measured half a wall second ago
    assert abs(clock.at_vehicle_time(links[0], measured) - (clock.t0_wall_s + 3.0 / 12.0)) < 1e-9
    assert clock.at_vehicle_time(FakeLink(9), 1.0) is None
