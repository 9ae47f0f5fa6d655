"""Fuzzing both ends of a link with frames from the real logs, mutated (gcs.protocol.fuzz): the
ground station's socket and a simulated vehicle take every one without an exception, count what they
drop, and keep handling the valid traffic. The long run: ``fm2gcs bench fuzz``."""

import itertools
import math
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from gcs.protocol.fuzz import MUTATIONS, command_frames, corpus_from_messages, hostile_frames, mutate
from gcs.protocol.px4 import MAVLINK as M
from gcs.vehicles.link import MavlinkSocket
from gcs.vehicles.tlog import read_tlog
from sim.autopilot import Autopilot
from sim.endpoint import SimVehicle
from sim.server import DEFAULT_HOME

DATA = Path(__file__).resolve().parents[2] / "data"


@pytest.fixture(scope="module")
def corpus():
    msgs = []
    for name in ("px4_sitl_offboard_mission.tlog", "ardupilot_real_quad_dronekit_flight_replay.tlog"):
        msgs += [m for _, m in itertools.islice(read_tlog(DATA / name), 6000)]
    frames = corpus_from_messages(msgs)
    assert len(frames) > 200
    return frames + command_frames() * 40  # the vehicle side's own input, often


def _vehicle():
    ap = Autopilot(1, DEFAULT_HOME, 0.0, preflight_s=0.0)
    v = SimVehicle(ap, ("127.0.0.1", 0), ("127.0.0.1", 9), None, None, time.monotonic)  # sockets never opened
    return v, v.links["gcs"]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1))
def test_both_ends_take_any_frame(corpus, seed):
    gcs = MavlinkSocket("udpin://127.0.0.1:0")  # not opened: its receive path only
    vehicle, link = _vehicle()
    peer = ("127.0.0.1", 14550)
    frames = list(hostile_frames(corpus, 1500, seed))
    for k, frame in enumerate(frames):
        gcs._datagram(frame, ("127.0.0.1", 18570))
        link._receive(frame, peer)
        if k % 20 == 0:
            vehicle.tick(k * 0.02, 0.02)
    assert link.counters.handler_errors == 0 and gcs.counters.handler_errors == 0
    assert link.counters.rx_packets + link.counters.bad_frames >= 1
    # the valid traffic is still handled: a vehicle's heartbeat after all that is heard
    hb = M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(M.MAVLink(None, 42, 1))
    gcs._datagram(hb, ("127.0.0.1", 18599))
    assert 42 in gcs.vehicles
    vehicle.tick(10.0, 0.02)
    assert all(math.isfinite(x) for x in vehicle.ap.position_ned)


@pytest.mark.parametrize("kind", MUTATIONS)
def test_each_kind_of_mutation_is_survived(corpus, kind):
    import random

    rng = random.Random(7)
    vehicle, link = _vehicle()
    gcs = MavlinkSocket("udpin://127.0.0.1:0")
    for frame in corpus[:300]:
        bad = mutate(frame, rng, kind)
        link._receive(bad, ("127.0.0.1", 14550))
        gcs._datagram(bad, ("127.0.0.1", 18570))
    assert link.counters.handler_errors == 0 and gcs.counters.handler_errors == 0
