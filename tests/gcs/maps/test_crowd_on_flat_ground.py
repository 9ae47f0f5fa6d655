"""A hundred vehicles planned over PX4 SITL's flat ground, as `fm2gcs fly --goal LAT,LON,AGL` grids it."""

import numpy as np

from gcs.cli.bench_swarm import flat_ground_plan


def test_a_block_of_99_followers_settles_at_its_goal_over_flat_ground():
    """`fly --goal 47.4067,8.5456,40 --shape block:99,60 --flight-level 3 --size-m 2400,3000` from the sim's
    home: the leader and 99 followers 60 m apart cross a kilometre of flat ground and settle at the goal. With
    each follower's B read afresh while settling, two followers swapped places 3 cells apart every cycle (each
    one's B followed the other's distance) until the 60 cycles of settling ran out, and the plan was refused;
    from FREE_B_SETTLE_CYCLES into the settling B stays and the places stop moving."""
    fp = flat_ground_plan(100, only_cycles=None)  # the plan bench swarm times, whole
    assert fp.positions.shape[1] == 100
    assert min(c.min_separation_cells for c in fp.cycles) >= 2.0
    assert np.linalg.norm(fp.positions[-1] - fp.cycles[-1].partial_goals, axis=1).max() < 1.0
