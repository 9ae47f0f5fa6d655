"""A hundred vehicles planned over PX4 SITL's flat ground, as `fm2gcs fly --goal LAT,LON,AGL` grids it."""

import numpy as np

from gcs.files.shape_spec import parse_shape
from gcs.maps.scenario import GeoEndpoint, MapOptions, map_scenario
from planner.fm2 import FlightLevel, FM2Params
from planner.formation import FormationParams, plan_formation


def test_a_block_of_99_followers_settles_at_its_goal_over_flat_ground():
    """`fly --goal 47.4067,8.5456,40 --shape block:99,60 --flight-level 3 --size-m 2400,3000` from the sim's
    home: the leader and 99 followers 60 m apart cross a kilometre of flat ground and settle at the goal. With
    each follower's B read afresh while settling, two followers swapped places 3 cells apart every cycle (each
    one's B followed the other's distance) until the 60 cycles of settling ran out, and the plan was refused;
    from FREE_B_SETTLE_CYCLES into the settling B stays and the places stop moving."""
    start, goal = GeoEndpoint(47.397742, 8.545594, 40.0), GeoEndpoint(47.4067, 8.5456, 40.0)
    ms = map_scenario(None, start, goal, MapOptions(headroom_m=200.0, size_m=(2400.0, 3000.0)),
                      flat_ground_amsl_m=488.0)
    params = FormationParams(parse_shape("block:99,60", ms.zoned.grid.cell_m), fm2=FM2Params(flight_level=FlightLevel(3)))
    fp = plan_formation(ms.zoned.grid, ms.start_ijk, ms.goal_ijk, params)
    assert fp.positions.shape[1] == 100
    assert min(c.min_separation_cells for c in fp.cycles) >= 2.0
    assert np.linalg.norm(fp.positions[-1] - fp.cycles[-1].partial_goals, axis=1).max() < 1.0
