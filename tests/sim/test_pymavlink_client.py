"""Raw pymavlink against the simulator over real UDP: PX4's answers, missions, offboard loss, bad input."""

import asyncio
import math
import socket
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from sim.server import Simulator
from tests.sim.conftest import sim_config


class Client:
    """A blocking pymavlink GCS, driven from a worker thread so the simulator's loop keeps running."""

    def __init__(self, port: int):
        self.port = port
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="common")
        self.mav = self.conn.mav

    def _wait(self, mtype, cond, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.conn.recv_match(type=mtype, blocking=True, timeout=0.05)
            if m is not None and cond(m):
                return m
        return None

    async def wait(self, mtype, cond=lambda m: True, timeout=5.0):
        return await asyncio.to_thread(self._wait, mtype, cond, timeout)

    async def collect(self, mtype, seconds):
        def _c():
            out, end = [], time.monotonic() + seconds
            while time.monotonic() < end:
                m = self.conn.recv_match(type=mtype, blocking=True, timeout=0.05)
                if m is not None:
                    out.append(m)
            return out
        return await asyncio.to_thread(_c)

    async def hello(self):
        self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert await self.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1) is not None

    def cmd(self, command, *p, target=1):
        p = list(p) + [0.0] * (7 - len(p))
        self.mav.command_long_send(target, 1, command, 0, *p)

    def close(self):
        self.conn.close()


@pytest.fixture
async def flying():
    cfg = sim_config(speed=4.0, preflight_s=0.2)
    async with Simulator(cfg) as sim:
        c = Client(sim.vehicles[0].local_port("gcs"))
        await c.hello()
        yield sim, c
        c.close()


async def test_heartbeat_is_px4(flying):
    sim, c = flying
    hb = await c.wait("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.custom_mode == 50593792 and hb.base_mode == 29


async def test_arm_takeoff_set_mode_two_acks_and_land(flying):
    sim, c = flying
    c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack = await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == 255
    c.cmd(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, 488.0 + 6.0)
    assert (await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_NAV_TAKEOFF)).result == 0
    pos = await c.wait("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 5500, timeout=10)
    assert pos is not None
    # OFFBOARD without a stream, airborne: ACCEPTED, then TEMPORARILY_REJECTED (PX4's two acks).
    c.cmd(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    acks = await c.collect("COMMAND_ACK", 0.5)
    assert [a.result for a in acks if a.command == M.MAV_CMD_DO_SET_MODE] == [0, 1]
    # Unknown command -> UNSUPPORTED; disarm in the air -> refused.
    c.cmd(31999)
    assert (await c.wait("COMMAND_ACK", lambda m: m.command == 31999)).result == M.MAV_RESULT_UNSUPPORTED
    c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert (await c.wait("COMMAND_ACK", lambda m: m.command == 400)).result != 0
    c.cmd(M.MAV_CMD_NAV_LAND)
    landed = await c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND, timeout=20)
    assert landed is not None
    hb = await c.wait("HEARTBEAT", lambda m: not (m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), timeout=10)
    assert hb is not None


async def test_offboard_stream_loss_returns_home(flying):
    sim, c = flying
    c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    c.cmd(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)
    await c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_IN_AIR, timeout=10)

    async def stream(seconds, n=5.0):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, n, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
            await asyncio.sleep(0.05)

    await stream(0.3)
    c.cmd(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
    await stream(1.0)
    assert sim.vehicles[0].ap.mode.name == "OFFBOARD"
    # stop streaming: after COM_OF_LOSS_T (1 s simulated) PX4 returns (no RC), failsafe status.
    hb = await c.wait("HEARTBEAT", lambda m: m.custom_mode == 84148224, timeout=3)
    assert hb is not None and hb.system_status == M.MAV_STATE_CRITICAL
    assert sim.vehicles[0].ap.failsafe
    # the stream resumes: back to offboard, no failsafe
    await stream(0.5)
    assert sim.vehicles[0].ap.mode.name == "OFFBOARD" and not sim.vehicles[0].ap.failsafe


async def test_mission_upload_download_and_flight(flying):
    sim, c = flying
    home = sim.vehicles[0].ap.home
    wps = [(M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 8.0), (M.MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, 8.0),
           (M.MAV_CMD_NAV_WAYPOINT, 10.0, 10.0, 8.0), (M.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0)]

    def item(seq, cmd, n, e, up):
        lat = home.lat_deg + n / 111_200
        lon = home.lon_deg + e / (111_200 * math.cos(math.radians(home.lat_deg)))
        return M.MAVLink_mission_item_int_message(1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, 0, 0, 0,
                                                  math.nan, int(lat * 1e7), int(lon * 1e7), up)

    c.mav.mission_count_send(1, 1, len(wps), 0)
    for expected in range(len(wps)):
        req = await c.wait("MISSION_REQUEST_INT")
        assert req.seq == expected
        if expected == 1:  # out of order: ignored, the same item is asked for again
            c.mav.send(item(3, *wps[3]))
            again = await c.wait("MISSION_REQUEST_INT")
            assert again.seq == 1
        c.mav.send(item(expected, *wps[expected]))
    ack = await c.wait("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ACCEPTED
    c.mav.mission_request_list_send(1, 1, 0)
    cnt = await c.wait("MISSION_COUNT")
    assert cnt.count == 4
    got = []
    for i in range(4):
        c.mav.mission_request_int_send(1, 1, i, 0)
        got.append(await c.wait("MISSION_ITEM_INT", lambda m, i=i: m.seq == i))
    c.mav.mission_ack_send(1, 1, 0, 0)
    assert [g.command for g in got] == [w[0] for w in wps]
    # PX4 may be started once MISSION_CURRENT says the new mission is NOT_STARTED (its check passed)
    assert await c.wait("MISSION_CURRENT", lambda m: m.mission_state == 2 and m.total == 4, timeout=5) is not None
    c.cmd(M.MAV_CMD_MISSION_START, 0, 3)
    assert (await c.wait("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_MISSION_START)).result == 0
    reached = set()
    end = time.monotonic() + 20
    while len(reached) < 3 and time.monotonic() < end:
        m = await c.wait("MISSION_ITEM_REACHED", timeout=1)
        if m is not None:
            reached.add(m.seq)
    assert {0, 1, 2} <= reached
    assert await c.wait("HEARTBEAT", lambda m: not (m.base_mode & 128), timeout=20) is not None


async def test_bad_input_is_counted_never_a_crash(flying):
    sim, c = flying
    v = sim.vehicles[0]
    link = v.links["gcs"]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(b"\xfd\x09garbage that is no frame\xfe\x01", ("127.0.0.1", c.port))
        s.sendto(bytes(range(256)) * 4, ("127.0.0.1", c.port))
        good = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(M.MAVLink(None, 255, 190))
        s.sendto(good[:7], ("127.0.0.1", c.port))  # truncated
    # a command for another system is not answered
    c.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=42)
    # NaN and huge setpoints are refused
    c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, math.nan, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
    c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, 1e30, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
    await asyncio.sleep(0.5)
    assert link.counters.bad_frames >= 1
    assert link.counters.ignored >= 1
    assert link.counters.refused_setpoints == 2
    assert not v.ap.armed
    assert sim.tick_errors == 0
    # still alive and answering
    c.cmd(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    av = await c.wait("AUTOPILOT_VERSION")
    assert av.capabilities == 59647


async def test_param_protocol(flying):
    sim, c = flying
    c.mav.param_request_read_send(1, 1, b"COM_OF_LOSS_T", -1)
    pv = await c.wait("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T")
    assert pv.param_value == pytest.approx(1.0)
    c.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", 7.5, M.MAV_PARAM_TYPE_REAL32)
    pv = await c.wait("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_VEL_MAX")
    assert pv.param_value == pytest.approx(7.5)
    c.mav.param_request_list_send(1, 1)
    allp = await c.collect("PARAM_VALUE", 0.5)
    assert len({p.param_id for p in allp}) == allp[0].param_count


async def test_faults_cut_and_restore(flying):
    sim, c = flying
    sim.set_faults(0, "gcs", cut=True)
    await asyncio.to_thread(lambda: [c.conn.recv_match(blocking=False) for _ in range(1000)])
    assert await c.wait("HEARTBEAT", timeout=1.5) is None
    sim.set_faults(0, "gcs", cut=False)
    assert await c.wait("HEARTBEAT", timeout=2.5) is not None


async def test_faults_loss_duplication_delay(flying):
    sim, c = flying
    # ATTITUDE: PX4's normal mode streams it at 15 Hz (60 a wall second at 4x), enough for a count whose
    # chance spread stays well inside the bounds (GLOBAL_POSITION_INT's 5 Hz gave 20: 4 of them seen once)
    base = len(await c.collect("ATTITUDE", 1.5))
    sim.set_faults(0, "gcs", loss=0.5)
    lossy = len(await c.collect("ATTITUDE", 1.5))
    assert 0.2 * base < lossy < 0.8 * base
    sim.set_faults(0, "gcs", loss=0.0, duplicate=1.0)
    dup = await c.collect("ATTITUDE", 1.5)
    seqs = [m.get_seq() for m in dup]
    assert len(seqs) > 1.6 * base and len(set(seqs)) < 0.6 * len(seqs)
    sim.set_faults(0, "gcs", duplicate=0.0, delay_s=0.4)
    c.cmd(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    t0 = time.monotonic()
    assert await c.wait("AUTOPILOT_VERSION", timeout=3) is not None
    assert time.monotonic() - t0 >= 0.7  # delayed both ways
    with pytest.raises(ValueError, match="unknown fault"):
        sim.set_faults(0, "gcs", jitter=1)
