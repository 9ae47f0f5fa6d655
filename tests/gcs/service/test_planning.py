"""Plans of the service's flights, in its worker process: a flight to a place over the service's ground."""

import json

import numpy as np
import pytest

from gcs.maps.zones import ZoneKind
from gcs.service.planning import PlacedPlan, formation_job
from gcs.service.schema import RequestRefused, parse_request

HOME = (47.397742, 8.545594, 0.0)
ZURICH = {"dem": "tests/data/zurich_srtm_1arcsec.tif", "zones": ["tests/data/zurich_nofly.geojson"], "cell_m": 15.0,
          "clearance_m": 15.0, "home": HOME}


def test_a_flight_to_a_place_plans_over_the_services_dem_around_its_zones_from_over_the_leaders_home():
    got = formation_job({"goal_geo": (47.3977, 8.5640, 40.0), "followers": 2}, ZURICH)
    assert isinstance(got, PlacedPlan), got
    assert [z.kind for z in got.zones] == [ZoneKind.EXCLUSION] and len(got.fence) == 4  # the hospital, as the fence
    plan, origin = got.plan, got.origin
    from gcs.protocol.geo import EnuFrame

    frame = EnuFrame(origin)
    lead = frame.to_geodetic(plan.trajectories[0].position_enu_m[[0, -1]])
    assert np.allclose(lead[0][:2], HOME[:2], atol=2e-4)  # starts over the leader's home (a cell's size)
    assert np.allclose(lead[1][:2], (47.3977, 8.5640), atol=2e-4)
    g = plan.grid  # over Zurich's ground (SRTM: 400-680 m AMSL), at about the goal's height above it
    ground = g.ground_top_m(g.enu_to_cell(plan.trajectories[0].position_enu_m[-1:]))[0] + origin.alt_amsl_m
    assert 380 < ground < 700 and 20 < lead[1][2] - ground < 60
    # the DEM's own ground for the map, finer than the grid's 15 m layers, and about the grid's ground
    assert got.ground_amsl_m.shape == g.shape[:2]
    tops = g.origin_enu_m[2] + (g.surface.astype(float) + 1.0) * g.cell_m + origin.alt_amsl_m
    free = g.surface < g.shape[2] - 1  # not under a zone's column
    assert np.all(np.abs(got.ground_amsl_m[free] - tops[free]) <= g.cell_m + 1.0)  # within a layer of it
    assert len(np.unique(np.round(got.ground_amsl_m))) > 3 * len(np.unique(tops))


def test_a_flight_to_a_place_beyond_the_dem_or_too_far_is_refused_in_one_line():
    got = formation_job({"goal_geo": (47.43, 8.546, 30.0), "followers": 2}, ZURICH)
    assert isinstance(got, dict) and "is not covered by the DEM" in got["error"] and "\n" not in got["error"]
    far = formation_job({"goal_geo": (40.0, 8.546, 30.0), "followers": 2}, {**ZURICH, "dem": None})
    assert far == {"error": "goal_geo is 821.9 km from the leader's home (at most 10 km)"}  # 7.4 degrees of latitude


@pytest.mark.parametrize("req, why", [
    ({"id": "a", "action": "fly"}, "give goal"),
    ({"id": "a", "action": "fly", "goal": [48, 40, 26], "goal_geo": [47.39, 8.55, 30]}, "give goal"),
    ({"id": "a", "action": "fly", "goal_geo": [47.39, 8.55, 30], "case": "case1"}, "no case or start"),
    ({"id": "a", "action": "fly", "goal_geo": [47.39, 8.55, 30], "start": [30, 40, 25]}, "no case or start"),
    ({"id": "a", "action": "fly", "goal_geo": [97.39, 8.55, 30]}, "goal_geo.0"),
    ({"id": "a", "action": "fly", "goal_geo": [47.39, 8.55, 1e9]}, "goal_geo.2"),
    ({"id": "a", "action": "fly", "goal_geo": [47.39, 8.55]}, "goal_geo.2"),
    ({"id": "a", "action": "fly", "goal_geo": ["47.39", 8.55, 30]}, "goal_geo.0"),
])
def test_a_goal_on_the_earth_is_checked_like_every_field(req, why):
    with pytest.raises(RequestRefused, match=why) as e:
        parse_request(json.dumps(req).encode(), 65536)
    assert "Value error" not in str(e.value)
    ok = parse_request(json.dumps({"id": "a", "action": "fly", "goal_geo": [47.39, 8.55, 30]}).encode(), 65536)
    assert ok.goal_geo == (47.39, 8.55, 30.0) and ok.goal is None
