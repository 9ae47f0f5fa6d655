"""Commands to the simulator over real UDP: acks, retries, refusals, PX4 modes."""

import asyncio

import pytest

from gcs.vehicles import commands
from gcs.vehicles.errors import CommandRefused, LinkTimeout, VehicleError
from gcs.protocol.geo import NedFrame
from gcs.protocol.px4 import FlightMode, LandedState


async def test_arm_takeoff_hold_reposition_return_land(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    ap = sim.vehicles[0].ap
    await commands.arm(link)
    await link.wait_until(lambda t: t.armed, 3.0, "armed")
    await commands.takeoff(link, alt_rel_m=8.0)
    await commands.wait_in_air(link, 20.0)
    await link.wait_until(lambda t: t.alt_rel_m is not None and t.alt_rel_m > 7.0, 20.0, "at 8 m")
    await commands.hold(link)
    assert link.telemetry.mode is FlightMode.HOLD
    lat, lon, alt = NedFrame(link.telemetry.local_origin).to_geodetic([10.0, 5.0, -12.0])
    from gcs.protocol.geo import GeoPoint
    await commands.reposition(link, GeoPoint(float(lat), float(lon), float(alt)))
    await link.wait_until(lambda t: abs(t.local_ned_m[0] - 10) < 1 and abs(t.local_ned_m[2] + 12) < 1, 20.0, "there")
    await commands.set_mode(link, FlightMode.POSITION)
    assert ap.mode is FlightMode.POSITION
    await commands.return_to_launch(link)
    await link.wait_until(lambda t: t.mode is FlightMode.RETURN, 3.0, "returning")
    await commands.land(link)
    await commands.wait_landed_disarmed(link, 60.0)
    assert link.telemetry.landed_state is LandedState.ON_GROUND and not ap.armed


async def test_refusals_name_the_command_and_the_answer(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    await commands.arm(link)
    await commands.takeoff(link, 5.0)
    await commands.wait_in_air(link, 20.0)
    with pytest.raises(CommandRefused, match=r"DO_SET_MODE OFFBOARD refused: TEMPORARILY_REJECTED.*Offboard"):
        await commands.set_mode(link, FlightMode.OFFBOARD)  # no setpoint stream
    with pytest.raises(CommandRefused, match=r"COMPONENT_ARM_DISARM refused: TEMPORARILY_REJECTED.*not landed"):
        await commands.disarm(link)
    with pytest.raises(CommandRefused, match="command 31999 refused: UNSUPPORTED"):
        await commands.send_command(link, 31999)


@pytest.mark.parametrize("alt_rel_m", [float("nan"), -1e30, 0.0, float("inf"), 1e4])
async def test_a_take_off_height_no_vehicle_should_fly_is_never_sent(gcs_and_sim, alt_rel_m):
    sock, sim, link = gcs_and_sim
    with pytest.raises(VehicleError, match=r"take-off height .* \(nothing sent\)"):
        await commands.takeoff(link, alt_rel_m)
    await asyncio.sleep(0.3)  # a command sent would have reached the simulator by now (4x, loopback)
    assert sim.vehicles[0].ap.mode is not FlightMode.TAKEOFF


async def test_retries_survive_loss_and_silence_times_out(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    sim.set_faults(0, "gcs", loss=0.3)
    for _ in range(3):  # half the round trips fail; retries still get every ack (all 16 fail: p = 2e-5)
        await commands.send_command(link, 512, (148,), timeout_s=0.3, retries=15)  # REQUEST_MESSAGE AUTOPILOT_VERSION
    sim.set_faults(0, "gcs", loss=0.0, cut=True)
    t0 = sock.now()
    # the tries share 3 x 0.2 s; each waits a few measured round trips (loopback: the 0.1 s floor)
    with pytest.raises(LinkTimeout, match=r"no answer to COMPONENT_ARM_DISARM after [3-9] tries in 0.6 s"):
        await commands.send_command(link, 400, (1,), timeout_s=0.2, retries=2)
    assert 0.55 < sock.now() - t0 < 1.5
    assert not sim.vehicles[0].ap.armed


async def test_mission_start_arms_and_flies(gcs_and_sim):
    from gcs.vehicles import mission
    sock, sim, link = gcs_and_sim
    home = link.telemetry.home
    items = mission.waypoint_mission([home], takeoff_alt_rel_m=5.0, land=True)
    await mission.upload(link, items)
    await asyncio.sleep(0.3)
    await commands.start_mission(link)
    await link.wait_until(lambda t: t.armed, 3.0, "armed by mission start")
    await commands.wait_landed_disarmed(link, 60.0)


async def test_in_progress_waits_for_the_final_answer():
    """A vehicle that answers IN_PROGRESS first (as PX4 does for long commands), then ACCEPTED."""
    import socket as so

    from gcs.vehicles.link import MavlinkSocket
    from gcs.protocol.px4 import MAVLINK as M
    from tests.sim.conftest import free_udp_port

    port = free_udp_port()
    async with MavlinkSocket(f"udpin://127.0.0.1:{port}") as sock:
        veh = so.socket(so.AF_INET, so.SOCK_DGRAM)
        veh.bind(("127.0.0.1", 0))
        veh.setblocking(False)
        mav = M.MAVLink(None, 7, 1)
        veh.sendto(M.MAVLink_heartbeat_message(2, 12, 29, 50593792, 3, 3).pack(mav), ("127.0.0.1", port))
        link = await sock.vehicle(7, timeout_s=2.0)
        loop = asyncio.get_running_loop()

        async def vehicle():
            parser = M.MAVLink(None)
            while True:
                data, addr = await loop.sock_recvfrom(veh, 2048)
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() == "COMMAND_LONG":
                        veh.sendto(M.MAVLink_command_ack_message(m.command, 5, 30, 0, 255, 190).pack(mav), addr)
                        await asyncio.sleep(0.6)  # longer than the ack time-out: IN_PROGRESS must hold it
                        veh.sendto(M.MAVLink_command_ack_message(m.command, 0, 100, 0, 255, 190).pack(mav), addr)
                        return m

        task = asyncio.create_task(vehicle())
        ack = await commands.send_command(link, 241, (1,), timeout_s=0.3, retries=0)  # PREFLIGHT_CALIBRATION
        assert ack.result == 0 and ack.progress == 100
        await task
        veh.close()
