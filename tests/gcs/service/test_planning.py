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


@pytest.mark.parametrize("extra, why", [
    ({"shape": "offsets:/etc/passwd"}, "shape"),                   # no file from the bus
    ({"shape": "block:200,60"}, "has 201 vehicles: a flight flies 2 to 100"),
    ({"shape": "block:99,nan"}, "shape"),
    ({"shape": "block:99,1e999"}, "expected finite numbers"),
    ({"shape": "block:3"}, "shape"),
    ({"shape": "block:3,60", "followers": 3}, "give shape or followers, not both"),
    ({"shape": "swarm:1,30"}, "has 1 vehicles"),
    ({"size_m": [100, 3000]}, "size_m.0"),
    ({"size_m": [3000, 1e9]}, "size_m.1"),
    ({"size_m": [3000]}, "size_m"),
    ({"vehicles": list(range(1, 103))}, "vehicles"),
])
def test_a_shape_and_a_map_size_in_a_request_are_checked_like_every_field(extra, why):
    req = {"id": "a", "action": "fly", "goal_geo": [47.39, 8.55, 30], **extra}
    with pytest.raises(RequestRefused, match=why):
        parse_request(json.dumps(req).encode(), 65536)
    with pytest.raises(RequestRefused, match="for a flight to a place"):  # the paper's cases fly followers
        parse_request(json.dumps({"id": "a", "action": "fly", "goal": [48, 40, 26], "shape": "block:3,60"}).encode(),
                      65536)


def test_a_hundred_in_a_block_is_asked_for_by_its_shape_and_planned_over_the_asked_extent(monkeypatch):
    """The request of the README's hundred (``fly --shape block:99,60 --size-m 2400,3000`` over flat ground):
    the shape sets the vehicles, the map has the extent asked; its first cycles are planned in the job."""
    import planner.formation as formation
    from gcs.maps.scenario import MapOptions

    req = parse_request(json.dumps({"id": "h", "action": "fly", "goal_geo": [47.4067, 8.5456, 40],
                                    "shape": "block:99,60", "size_m": [2400, 3000]}).encode(), 65536)
    assert req.n_vehicles == 100
    seen, real = {}, formation.plan_formation

    def first_cycles(grid, start, goal, params, **kw):
        seen["grid"], seen["n"] = grid, params.shape.n_vehicles
        return real(grid, start, goal, params, only_cycles=2)

    monkeypatch.setattr(formation, "plan_formation", first_cycles)
    got = formation_job(req.model_dump(), {**ZURICH, "dem": None, "zones": [], "home": (47.397742, 8.545594, 488.0)})
    assert isinstance(got, PlacedPlan) and seen["n"] == 100 and len(got.plan.cycles) == 2, got
    g = seen["grid"]
    assert (g.shape[0] * g.cell_m, g.shape[1] * g.cell_m) == pytest.approx((2400, 3000), abs=MapOptions.cell_m)
