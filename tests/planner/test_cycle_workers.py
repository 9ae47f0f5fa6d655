"""A cycle's vehicles advanced side by side in forked processes: the same plan to the bit, the same refusal,
and no process left behind."""

import multiprocessing as mp
from dataclasses import replace

import numpy as np
import pytest

from planner.formation import FormationError, FormationParams, plan_formation
from planner.scenarios import PAPER_GOAL_IJK, PAPER_START_IJK, case_params, paper_scenario
from planner.shapes import block
from tests.planner.test_formation import _valley


def _same(a, b) -> None:
    assert len(a.cycles) == len(b.cycles)
    for x, y in zip(a.cycles, b.cycles):
        for field in ("positions", "partial_goals", "b", "heading_xy", "height_above_ground_cells"):
            assert np.array_equal(getattr(x, field), getattr(y, field)), field


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_a_block_of_sixteen_planned_on_two_processes_is_the_one_process_plan_to_the_bit(case):
    sc = paper_scenario()
    params = replace(case_params(case), shape=block(15, 3.0))
    alone = plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, params, only_cycles=12)
    seen = []
    split = plan_formation(sc.grid, PAPER_START_IJK, PAPER_GOAL_IJK, params, only_cycles=12, workers=2,
                           progress=lambda c, done: seen.append(len(mp.active_children())))
    assert seen == [2] * 12  # the two workers ran every cycle
    _same(alone, split)
    assert not mp.active_children()


def test_a_vehicle_walled_in_is_refused_as_on_one_process_and_the_workers_end(monkeypatch):
    """The valley's block of 13 (walled in since cycle 1, refused at cycle 4) split over processes from 2
    vehicles on: the same vehicle, cycle and words; the workers end with the refusal."""
    import planner.formation as formation

    monkeypatch.setattr(formation, "MIN_VEHICLES", 2)
    params = FormationParams(block(12, 2.0), safe_distance_cells=2.0)
    with pytest.raises(FormationError) as alone:
        plan_formation(_valley(), (6, 20, 10), (54, 20, 10), params)
    with pytest.raises(FormationError) as split:
        plan_formation(_valley(), (6, 20, 10), (54, 20, 10), params, workers=2)
    assert "close the way since cycle 1" in str(alone.value)
    assert str(split.value) == str(alone.value)
    assert not mp.active_children()
