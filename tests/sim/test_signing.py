"""MAVLink 2 signing on a simulated vehicle over real UDP: unsigned, another key, replayed and stale
commands are refused and counted; SETUP_SIGNING sets, changes and clears the key as PX4 does."""

import asyncio
import dataclasses
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import common as M

from gcs.protocol.counters import LinkCounters
from gcs.protocol.signing import MAX_AGE_TICKS, SigningKey, SigningState, signing_timestamp_now
from gcs.vehicles import commands
from gcs.vehicles.errors import VehicleError
from gcs.vehicles.link import MavlinkSocket
from sim.server import Simulator
from tests.gcs.conftest import shared_port_config, sim_listen_ports, sim_process
from tests.sim.conftest import free_udp_port, sim_config
from tests.sim.test_pymavlink_client import Client

KEY = SigningKey(bytes(range(32)))
OTHER = SigningKey(bytes(range(100, 132)))


def _arm(mav, arm=1):
    return M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0, 0, 0).pack(mav)


@pytest.fixture
async def signed():
    cfg = dataclasses.replace(sim_config(speed=4.0, preflight_s=0.2), signing_key=KEY)
    async with Simulator(cfg) as sim:
        c = Client(sim.vehicles[0].local_port("gcs"))
        c.mav = c.conn.mav = M.MAVLink(c.conn, 255, 190)  # MAVLink 2: signing needs it (mavutil speaks 1.0 here)
        c.mav.robust_parsing = True
        SigningState(KEY.for_vehicle(1), LinkCounters()).attach(c.mav)  # vehicle 1's own key
        await c.hello()  # the vehicle's answers are signed, and heard
        yield sim, c
        c.close()


async def _armed_after(c, packet) -> bool:
    c.conn.write(packet)
    await c.collect(None, 0.5)
    hb = await c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


async def test_only_commands_signed_with_the_key_and_fresh_are_executed(signed):
    sim, c = signed
    link = sim.vehicles[0].links["gcs"]
    plain = M.MAVLink(None, 255, 190)
    assert not await _armed_after(c, _arm(plain)) and link.counters.unsigned >= 1
    wrong = M.MAVLink(None, 255, 190)
    SigningState(OTHER, LinkCounters()).attach(wrong)
    assert not await _armed_after(c, _arm(wrong)) and link.counters.bad_signature >= 1
    stale = M.MAVLink(None, 255, 190)
    SigningState(KEY.for_vehicle(1), LinkCounters(), link_id=7).attach(stale)
    stale.signing.timestamp = signing_timestamp_now() - MAX_AGE_TICKS - 10 * 100_000
    assert not await _armed_after(c, _arm(stale)) and link.counters.stale >= 1
    good = _arm(c.mav)  # signed with the key: executed once
    assert await _armed_after(c, good)
    assert not await _armed_after(c, _arm(c.mav, 0))
    assert not await _armed_after(c, good) and link.counters.replayed >= 1  # the same packet again: a replay


async def test_the_ground_station_flies_with_the_key_and_hears_nothing_unsigned(signed):
    sim, _ = signed
    gcs_port = sim.vehicles[0].local_port("gcs")
    async with MavlinkSocket(f"udpout://127.0.0.1:{gcs_port}", signing=KEY) as sock:
        await asyncio.sleep(3.2)  # the pymavlink client falls silent: the ground station becomes the peer
        link = await sock.vehicle(1, 5.0)
        await commands.wait_ready(link, 10.0)
        await commands.arm(link)
        assert sim.vehicles[0].ap.armed
        await commands.disarm(link)
        # a command to every system, signed with a fleet's key, would be obeyed by any vehicle it is replayed to
        with pytest.raises(VehicleError, match="target 0.* never sent on a signed link"):
            link.send(M.MAVLink_command_long_message(0, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        await asyncio.sleep(0.5)
        assert not sim.vehicles[0].ap.armed
    refused = sim.vehicles[0].links["gcs"].counters.bad_signature
    async with MavlinkSocket(f"udpout://127.0.0.1:{gcs_port}", signing=OTHER) as sock:
        with pytest.raises(Exception, match="no heartbeat"):
            await sock.vehicle(1, 4.0)  # a station with another key: refused, so never the vehicle's peer
    assert sim.vehicles[0].links["gcs"].counters.bad_signature > refused


def test_signing_setup_sets_and_the_key_is_then_required(tmp_path):
    proc = sim_process("--vehicles", "1", "--preflight-s", "0.3", "--gcs-port-base", "0",
                       "--gcs-remote", str(free_udp_port()), "--no-api-link")
    ports = sim_listen_ports(proc)
    url = f"udpout://127.0.0.1:{ports[0]}"
    key = tmp_path / "fleet.key"
    key.write_text(KEY.secret.hex())

    def fm2gcs(*args, env=None):
        return subprocess.run([sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=60,
                              env=env)
    try:
        up = fm2gcs("signing", "setup", "--to", url, "--key-file", str(key))
        assert up.returncode == 0 and f"vehicle 1: signing on, its key id {KEY.for_vehicle(1).key_id} (of the fleet key {KEY.key_id})" in up.stdout, up.stderr
        assert KEY.secret.hex() not in up.stdout + up.stderr
        st = fm2gcs("status", url, "--duration", "1", "--signing-key-file", str(key))
        assert st.returncode == 0 and "LINK OK" in st.stdout, st.stderr
        again = fm2gcs("signing", "setup", "--to", url, "--key-file", str(key), "--connect-timeout", "3")
        assert again.returncode == 2  # unsigned SETUP_SIGNING: the vehicle keeps its key, and its packets fail ours
    finally:
        proc.terminate()
        proc.wait(timeout=10)


async def test_a_signing_ground_station_never_takes_an_unsigned_vehicle():
    cfg = sim_config(speed=4.0, preflight_s=0.2)  # a vehicle without a key, or someone pretending to be one
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpout://127.0.0.1:{sim.vehicles[0].local_port('gcs')}", signing=KEY) as sock:
        with pytest.raises(Exception, match="no heartbeat"):
            await sock.vehicle(1, 3.0)
        assert sock.counters.unsigned > 0 and sock.vehicles == {}


async def test_a_command_signed_for_one_vehicle_is_refused_by_another_of_the_fleet():
    """Each vehicle holds its own key, derived from the fleet's: the ground station's signed ARM for vehicle 1,
    captured off the air and sent to vehicle 2, is a bad signature there (with one key for the whole fleet it
    verified, and only the target stood in the way; a broadcast target armed the other vehicle)."""
    import socket

    from gcs.vehicles.tlog import TlogWriter

    cfg = dataclasses.replace(sim_config(n=2, speed=4.0, preflight_s=0.2), signing_key=KEY)
    air = TlogWriter(None)  # what a listener on the radio hears the ground station send
    async with Simulator(cfg) as sim, MavlinkSocket(f"udpout://127.0.0.1:{sim.vehicles[0].local_port('gcs')}", signing=KEY,
                                                    tlog=air) as sock:
        link = await sock.vehicle(1, 5.0)
        await commands.wait_ready(link, 10.0)
        await commands.arm(link)
        await commands.disarm(link)
        parser = M.MAVLink(None)
        parser.robust_parsing = True
        arms = [rec[8:] for rec in air._held if (m := parser.parse_char(rec[8:])) is not None
                and m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1]
        assert arms, "the ground station's ARM was not in its log"
        other = sim.vehicles[1]
        before = other.links["gcs"].counters.bad_signature
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as radio:
            for packet in arms:
                radio.sendto(packet, ("127.0.0.1", other.local_port("gcs")))
        await asyncio.sleep(0.5)
        assert other.links["gcs"].counters.bad_signature >= before + len(arms) and not other.ap.armed
        assert KEY.for_vehicle(1).key_id != KEY.for_vehicle(2).key_id != KEY.key_id


def _captured_arms(air) -> list[bytes]:
    """The signed ARM packets a listener on the radio heard the ground station send (its tlog's records)."""
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    return [rec[8:] for rec in air._held if (m := parser.parse_char(rec[8:])) is not None
            and m.get_type() == "COMMAND_LONG" and m.command == M.MAV_CMD_COMPONENT_ARM_DISARM and m.param1 == 1]


@pytest.mark.parametrize("station_on", [True, False], ids=["station-connected", "station-gone"])
async def test_after_a_reboot_a_captured_command_is_refused_once_the_ground_station_has_spoken(station_on):
    """PX4 (source: mavlink_signing_storage.cpp and MAVLink's check) forgets its incoming streams at a reboot
    and takes a packet of an unseen stream up to a minute older than its own timestamp, and so does the
    simulator. The ground station's signed heartbeat (1 Hz, to each vehicle) makes its stream seen again:
    from then on its captured ARM is an old packet of a known stream, refused. With no ground station
    speaking after the reboot the window is PX4's own: the capture arms the vehicle it was signed for."""
    import socket

    from gcs.vehicles.tlog import TlogWriter

    port, gcs_port = free_udp_port(), free_udp_port()
    cfg = dataclasses.replace(shared_port_config(1, gcs_port, speed=4.0), signing_key=KEY)
    cfg = dataclasses.replace(cfg, ports=(dataclasses.replace(cfg.ports[0], gcs_local=port),))  # PX4's port stays
    air = TlogWriter(None)
    sock = MavlinkSocket(f"udpin://127.0.0.1:{gcs_port}", signing=KEY, tlog=air)
    await sock.__aenter__()
    try:
        async with Simulator(cfg):
            link = await sock.vehicle(1, 5.0)
            await commands.wait_ready(link, 10.0)
            await commands.arm(link)
            await commands.disarm(link)
        arms = _captured_arms(air)
        assert arms, "the ground station's ARM was not in its log"
        if not station_on:
            await sock.__aexit__(None, None, None)
        async with Simulator(cfg) as rebooted:  # the same vehicle, booted again on its port
            vehicle = rebooted.vehicles[0]
            await asyncio.sleep(2.5)  # its checks pass; the station's heartbeats, if it is there, reach it
            assert (vehicle.links["gcs"].counters.rx_packets > 0) is station_on
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as radio:
                for packet in arms:
                    radio.sendto(packet, ("127.0.0.1", port))
            await asyncio.sleep(0.5)
            assert vehicle.ap.armed is (not station_on)
            if station_on:
                assert vehicle.links["gcs"].counters.replayed >= len(arms)
    finally:
        if station_on:
            await sock.__aexit__(None, None, None)
