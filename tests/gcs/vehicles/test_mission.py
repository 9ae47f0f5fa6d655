"""The mission client against the simulator over real UDP (a QGroundControl .plan up and back)."""

import json

import pytest

from gcs.vehicles import mission
from gcs.errors import GcsError
from gcs.protocol.geo import EnuFrame, GeoPoint
from gcs.protocol.mission_item import MissionItem
from gcs.vehicles.mission import MissionType
from gcs.protocol.px4 import MAVLINK as M
from gcs.files.qgc_plan import Plan, parse_plan, plan_to_json
from tests.gcs.files.test_qgc_plan import QGC_PLAN


def _square(home: GeoPoint, side_m: float = 20.0, alt_m: float = 10.0) -> list[GeoPoint]:
    f = EnuFrame(home)
    return [GeoPoint(*map(float, f.to_geodetic([e, n, alt_m]))) for e, n in
            [(0, side_m), (side_m, side_m), (side_m, 0)]]


def _fence(home: GeoPoint) -> list[MissionItem]:
    f = EnuFrame(home)
    corners = [f.to_geodetic(c) for c in ([-100, -100, 0], [100, -100, 0], [100, 100, 0], [-100, 100, 0])]
    items = [MissionItem(M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_FRAME_GLOBAL, (4.0, 0, 0, 0),
                         int(round(c[0] * 1e7)), int(round(c[1] * 1e7)), 0.0) for c in corners]
    items.append(MissionItem(M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_FRAME_GLOBAL, (15.0, 0, 0, 0),
                             int(round(home.lat_deg * 1e7)) + 3000, int(round(home.lon_deg * 1e7)), 0.0))
    return items


async def test_upload_verified_download_and_clear_for_all_three_types(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    home = link.telemetry.home
    wps = mission.waypoint_mission(_square(home), takeoff_alt_rel_m=10.0, speed_mps=6.0)
    rally = [MissionItem(M.MAV_CMD_NAV_RALLY_POINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, 0),
                         int(round(home.lat_deg * 1e7)) + 5000, int(round(home.lon_deg * 1e7)), 20.0)]
    await mission.upload_verified(link, wps)
    await mission.upload_verified(link, _fence(home), MissionType.FENCE)
    await mission.upload_verified(link, rally, MissionType.RALLY)
    ap = sim.vehicles[0].ap
    assert [i.command for i in ap.missions[M.MAV_MISSION_TYPE_MISSION]] == [i.command for i in wps]
    assert len(ap.missions[M.MAV_MISSION_TYPE_FENCE]) == 5 and len(ap.missions[M.MAV_MISSION_TYPE_RALLY]) == 1
    back = await mission.download(link)
    assert all(a.kept_as(b) for a, b in zip(wps, back)) and len(back) == len(wps)
    # fence points come back as PX4 keeps them (mission_fence_point_s): frame _INT, autocontinue 0 though sent
    # 1, only param1 (vertex count, radius); rally points keep their autocontinue
    fence_back = await mission.download(link, MissionType.FENCE)
    assert [f.frame for f in fence_back] == [M.MAV_FRAME_GLOBAL_INT] * 5
    assert not any(f.autocontinue for f in fence_back) and all(i.autocontinue for i in _fence(home))
    assert [f.params[0] for f in fence_back] == [4.0] * 4 + [15.0]
    assert all(r.autocontinue for r in await mission.download(link, MissionType.RALLY))
    await mission.clear(link, MissionType.FENCE)
    assert await mission.download(link, MissionType.FENCE) == []
    assert len(await mission.download(link, MissionType.MISSION)) == len(wps)  # other types untouched


async def test_upload_survives_packet_loss(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    sim.set_faults(0, "gcs", loss=0.3)
    wps = mission.waypoint_mission(_square(link.telemetry.home) * 3, takeoff_alt_rel_m=10.0)
    await mission.upload(link, wps, timeout_s=0.5, retries=20)
    sim.set_faults(0, "gcs", loss=0.0)
    back = await mission.download(link)
    assert len(back) == len(wps) and all(a.kept_as(b) for a, b in zip(wps, back))


async def test_refused_item_is_a_clear_error(gcs_and_sim):
    sock, sim, link = gcs_and_sim
    bad = [MissionItem(31999, M.MAV_FRAME_GLOBAL, (0, 0, 0, 0), 1, 1, 1.0)]
    with pytest.raises(GcsError, match="mission upload refused: MAV_MISSION_UNSUPPORTED"):
        await mission.upload(link, bad)


def test_waypoint_mission_needs_a_point():
    with pytest.raises(GcsError, match="at least one waypoint"):
        mission.waypoint_mission([])


async def test_plan_file_to_vehicle_and_back(gcs_and_sim, tmp_path):
    sock, sim, link = gcs_and_sim
    plan = parse_plan(json.dumps(QGC_PLAN))
    await mission.upload_verified(link, plan.mission)
    await mission.upload_verified(link, plan.fence, MissionType.FENCE)
    await mission.upload_verified(link, plan.rally, MissionType.RALLY)
    back = Plan(await mission.download(link), await mission.download(link, MissionType.FENCE),
                await mission.download(link, MissionType.RALLY))
    assert plan_to_json(back)["geoFence"] == plan_to_json(plan)["geoFence"]
    assert plan_to_json(back)["mission"]["items"] == plan_to_json(plan)["mission"]["items"]


async def test_px4_refuses_a_terrain_frame_item_and_keeps_the_old_mission(gcs_and_sim):
    from gcs.vehicles.errors import MissionError

    sock, sim, link = gcs_and_sim
    home = link.telemetry.home
    good = mission.waypoint_mission([home], land=False)
    await mission.upload_verified(link, good)
    bad = [MissionItem(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT, (0.0, 2.0, 0.0, float("nan")),
                       good[0].x, good[0].y, 30.0)]
    with pytest.raises(MissionError) as e:
        await mission.upload(link, bad)
    assert e.value.result == M.MAV_MISSION_UNSUPPORTED_FRAME and not e.value.retryable  # ACK 2, as PX4
    back = await mission.download(link)
    assert len(back) == 1 and good[0].kept_as(back[0])
    assert back[0].frame == M.MAV_FRAME_GLOBAL_INT  # handed back in the _INT form of the frame sent (0)
