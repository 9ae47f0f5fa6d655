"""The level shares ``fm2gcs reproduce`` reports: over the whole route, and between the transitions beside it."""

import numpy as np

from gcs.jobs.flights import plan_case
from gcs.report.formation_report import level_lines, level_shares


def test_the_level_share_is_judged_over_every_cycle_position_and_the_transitions_are_reported_beside_it():
    """Case 2 (to a goal 40 cells on, at the level): the whole-route share counts every cycle position (the initial one too),
    measured here from the terrain directly; the judged share leaves out the climb from the start and the
    descent to the goal, and says how many positions it kept (to the paper's goal the leader's "100 %" was judged on 160 of 465)."""
    plan = plan_case("case2", (70, 40, 26))
    shares = level_shares(plan)
    level = plan.params.fm2.flight_level.level_cells
    pos = np.concatenate([[plan.initial_positions], plan.positions])
    assert list(shares) == plan.vehicle_names
    for i, name in enumerate(plan.vehicle_names):
        cells = np.rint(pos[:, i, :2]).astype(int)
        agl = pos[:, i, 2] - plan.grid.surface[cells[:, 0], cells[:, 1]]
        s = shares[name]
        assert s["points"] == len(pos) == len(plan.cycles) + 1
        assert abs(s["whole"] - float(np.mean(np.abs(agl - level) <= 1.0))) < 1e-12
    leader = shares["leader"]  # it starts 11 cells above its level: that climb is left out of "judged"
    assert 0 < leader["judged_points"] < leader["points"] and leader["start_cells"] > 0
    assert leader["whole"] < leader["judged"]  # (38 % and 100 % on 2026-12-18): both are reported
    lines = level_lines(shares, "holding the level")
    assert len(lines) == 2 and "whole route" in lines[0] and f"of {len(pos)}, transitions" in lines[1]
    assert level_lines(level_shares(plan_case("case1", (48, 40, 26))), "case 1") == []
