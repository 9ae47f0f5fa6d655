"""A link that loses 30 % of the packets each way, delays and duplicates them: missions still go up
and are verified, commands get through, the offboard stream keeps the vehicle in offboard."""

from gcs.protocol.geo import GeoPoint, NedFrame
from gcs.protocol.px4 import FlightMode
from gcs.vehicles import commands, mission
from gcs.vehicles.offboard import OffboardStreamer, start_offboard

LOSSY = dict(loss=0.3, delay_s=0.02, duplicate=0.1)


async def test_uploads_commands_and_offboard_hold_on_a_lossy_link(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    frame = NedFrame(sim.vehicles[0].ap.home)
    points = [GeoPoint(*map(float, frame.to_geodetic([10.0 * k, 5.0 * k, -20.0]))) for k in range(4)]
    items = mission.waypoint_mission(points, land=True)
    sim.set_faults(0, "gcs", **LOSSY)
    for _ in range(8):  # every one verified by a download
        await mission.upload_verified(link, items)
    held = sim.vehicles[0].ap.missions[0]
    assert len(held) == len(items) and all(a.kept_as(b.as_px4_returns()) for a, b in zip(items, held))
    assert link.loss_ratio > 0.15 and link.copies() == 2  # the link measured as lossy: steps sent twice
    for _ in range(10):
        await commands.send_command(link, 512, (148,))  # REQUEST_MESSAGE AUTOPILOT_VERSION: every one acked
    await commands.arm(link)
    await commands.takeoff(link, 10.0)
    await link.wait_until(lambda t: t.alt_rel_m is not None and t.alt_rel_m > 9.0, 30.0, "at 10 m")
    async with OffboardStreamer(rate_hz=20.0) as streamer:
        await start_offboard(streamer, link)
        start = sock.now()
        while sock.now() - start < 3.0:  # 12 s of the vehicle's time at 4x, a setpoint lost in three
            await link.wait_for("HEARTBEAT", timeout_s=2.0)
            assert sim.vehicles[0].ap.mode is FlightMode.OFFBOARD and not sim.vehicles[0].ap.failsafe
        await commands.land(link)
    await commands.wait_landed_disarmed(link, 60.0)
