"""A link is its peer, not whoever writes to the port: junk and strangers never take a vehicle's link."""

import asyncio
import socket

from pymavlink.dialects.v20 import common as M

from tests.sim.test_pymavlink_client import flying  # noqa: F401  (fixture)


async def _keep_talking(c, seconds):
    for _ in range(int(seconds / 0.5)):
        c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        await asyncio.sleep(0.5)


async def test_junk_and_a_second_sender_never_steal_the_link(flying):
    sim, c = flying
    link = sim.vehicles[0].links["gcs"]
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    stranger.setblocking(False)
    try:
        talk = asyncio.create_task(_keep_talking(c, 3.0))
        mav = M.MAVLink(None, 77, 190)
        bad0, foreign0 = link.counters.bad_frames, link.counters.foreign
        for _ in range(20):
            stranger.sendto(b"\x00", ("127.0.0.1", c.port))  # one byte: the attack that used to steal the link
            stranger.sendto(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav), ("127.0.0.1", c.port))
            await asyncio.sleep(0.05)
        got = await c.collect("HEARTBEAT", 1.5)  # the real client is still answered
        await talk
        assert any(m.get_srcSystem() == 1 for m in got)
        assert link.counters.bad_frames >= bad0 + 20 and link.counters.foreign >= foreign0 + 20
        try:
            leaked = stranger.recv(4096)
        except BlockingIOError:
            leaked = b""
        assert leaked == b""  # the stranger hears nothing
    finally:
        stranger.close()
