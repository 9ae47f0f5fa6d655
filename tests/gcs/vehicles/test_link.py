"""The GCS link against the simulator over real UDP: connection strings, demux, heartbeat, link loss, tlog."""

import asyncio
import socket
import subprocess
import sys

import pytest

from gcs.errors import GcsError
from gcs.protocol.framing import encode, new_parser
from gcs.protocol.px4 import MAVLINK as M
from gcs.vehicles.connection import LinkMode, parse_connection
from gcs.vehicles.link import MavlinkSocket
from gcs.vehicles.tlog import TlogWriter, read_tlog
from sim.server import Simulator
from tests.gcs.conftest import shared_port_config
from tests.sim.conftest import free_udp_port


@pytest.mark.parametrize("text, mode, host, port", [
    ("udpin:0.0.0.0:14550", LinkMode.LISTEN, "0.0.0.0", 14550),
    ("udp:127.0.0.1:14550", LinkMode.LISTEN, "127.0.0.1", 14550),
    ("udp://:14540", LinkMode.LISTEN, "0.0.0.0", 14540),
    ("udpin://0.0.0.0:14541", LinkMode.LISTEN, "0.0.0.0", 14541),
    ("udpout:127.0.0.1:18570", LinkMode.SEND_TO, "127.0.0.1", 18570),
    ("udpout://10.0.0.2:18571", LinkMode.SEND_TO, "10.0.0.2", 18571),
])
def test_connection_strings(text, mode, host, port):
    spec = parse_connection(text)
    assert (spec.mode, spec.host, spec.port) == (mode, host, port)
    assert parse_connection(str(spec)) == spec


@pytest.mark.parametrize("text", ["serial:/dev/ttyUSB0", "udp://:abc", "udpout://:18570", "14550", "udp://:70000"])
def test_bad_connection_strings_are_one_line_errors(text):
    with pytest.raises(GcsError) as e:
        parse_connection(text)
    assert "\n" not in str(e.value) and text in str(e.value)


async def test_one_socket_many_vehicles_heartbeat_and_ages():
    port = free_udp_port()
    async with Simulator(shared_port_config(3, port)) as sim, MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        links = await sock.wait_vehicles(3, timeout_s=5.0)
        assert [l.system_id for l in links] == [1, 2, 3]
        assert len({l.remote for l in links}) == 3  # each answered at its own address
        await asyncio.sleep(2.2)
        now = sock.now()
        for link, v in zip(links, sim.vehicles):
            t = link.telemetry
            assert t.age_s(t.heartbeat_t_s, now) < 1.5 and t.age_s(t.position_t_s, now) < 0.5
            assert t.age_s(t.attitude_t_s, now) < 0.5 and t.battery_remaining is not None and t.gps_fix == 3
            assert t.home is not None and abs(t.home.lon_deg - v.ap.home.lon_deg) < 1e-7
            assert t.landed_state is not None and t.mode is not None and not t.armed
            assert t.local_origin == t.ekf_origin or t.local_origin == t.home
            # the GCS heartbeat reached every vehicle: about 1 Hz for 2.2 s
            assert 2 <= v.links["gcs"].counters.rx_packets <= 5


async def test_link_loss_after_3_s_and_recovery(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    assert link.connected
    sim.set_faults(0, "gcs", cut=True)
    await asyncio.sleep(2.0)
    assert link.connected  # not lost before 3 s
    await asyncio.sleep(1.6)
    assert not link.connected and link.losses == 1
    sim.set_faults(0, "gcs", cut=False)
    await link.wait_for("HEARTBEAT", timeout_s=3.0)
    assert link.connected and link.recoveries == 1


async def test_garbage_and_foreign_systems_are_counted(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    import socket as so
    from pymavlink.dialects.v20 import common as M
    s = so.socket(so.AF_INET, so.SOCK_DGRAM)
    s.sendto(b"\xfd\x09garbage-not-mavlink" * 3, ("127.0.0.1", sock.local_port))
    other = M.MAVLink(None, 200, 1)
    s.sendto(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(other),
             ("127.0.0.1", sock.local_port))
    s.close()
    await asyncio.sleep(0.3)
    assert sock.counters.bad_frames >= 1 and sock.counters.foreign >= 1
    assert 200 not in sock.vehicles and link.connected


async def test_every_packet_in_and_out_is_recorded_as_tlog(tmp_path):
    port = free_udp_port()
    path = tmp_path / "live.tlog"
    with TlogWriter(path) as tlog:
        async with Simulator(shared_port_config(2, port)), \
                MavlinkSocket(f"udpin://127.0.0.1:{port}", tlog=tlog) as sock:
            await sock.wait_vehicles(2, timeout_s=5.0)
            await asyncio.sleep(1.5)
        rx, tx = sock.counters.rx_packets, sock.counters.tx_packets
    msgs = list(read_tlog(path))
    assert len(msgs) == rx + tx  # the simulator sends one frame per datagram
    by_sys = {}
    for _, m in msgs:
        by_sys[m.get_srcSystem()] = by_sys.get(m.get_srcSystem(), 0) + 1
    assert set(by_sys) == {1, 2, 255} and by_sys[255] == tx
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "HEARTBEAT", str(path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.count("HEARTBEAT") >= 4


async def test_a_second_source_claiming_a_vehicles_id_is_dropped_and_counted(gcs_and_sim):
    import socket

    from pymavlink.dialects.v20 import common as M

    sock, sim, link = gcs_and_sim
    real = link.remote
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(("127.0.0.1", 0))
    mav = M.MAVLink(None, 1, 1)  # claims to be vehicle 1
    try:
        for _ in range(10):
            fake.sendto(M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 129, 0x04040000, 4, 3)
                        .pack(mav), ("127.0.0.1", sock.local_port))
            fake.sendto(M.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
                        ("127.0.0.1", sock.local_port))
            await asyncio.sleep(0.05)
        await asyncio.sleep(0.3)
    finally:
        fake.close()
    assert link.remote == real and sock.counters.impostors == 20
    assert not link.telemetry.armed and abs(link.telemetry.position.lat_deg - sim.vehicles[0].ap.home.lat_deg) < 1e-3
    assert sorted(sock.vehicles) == [1]


async def test_a_burst_that_queued_while_the_loop_was_busy_is_read_in_one_pass():
    # asyncio's datagram transport reads one datagram a pass of the event loop: a busy ground station with many
    # vehicles on one socket read ever older packets. Here 150 wait in the socket; a few passes read them all
    # (each pass reads for gcs.protocol.udp.READ_BUDGET_S, then lets the timers due run), not 150.
    async with MavlinkSocket("udpin://127.0.0.1:0") as sock:
        mav = new_parser(1, 1)
        heartbeat = mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_STANDBY)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(150):
                s.sendto(encode(mav, heartbeat), ("127.0.0.1", sock.local_port))
        passes = 0
        while sock.counters.rx_packets < 150 and passes < 40:
            await asyncio.sleep(0)
            passes += 1
        assert sock.counters.rx_packets == 150 and passes <= 15
