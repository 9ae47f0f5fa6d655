"""Spread transfers: vehicles standing close together never come closer than the safe distance once
two of them are above the take-off zone, whatever their homes and starts."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.flight.spread import NEAR_GROUND_M, least_separation_above_ground, plan_spread, spread_trajectories
from gcs.flight.transfer import TRANSFER_ACROSS, TRANSFER_DOWN, TRANSFER_UP

SAFE_M = 30.0


def _fly(homes_xy, starts):
    ups = np.column_stack([homes_xy, np.full(len(homes_xy), 10.0)])  # hovering at take-off height
    floors = np.maximum(starts[:, 2], 40.0)
    legs = plan_spread(ups, starts, floors, SAFE_M + 2.0)
    return legs, spread_trajectories(legs)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 5), st.floats(1.0, 10.0), st.data())
def test_no_two_vehicles_above_the_take_off_zone_come_closer_than_safe(n, spacing_m, data):
    homes = np.column_stack([np.arange(n) * spacing_m, np.zeros(n)])  # a line on a field, a few metres apart
    # starts of a formation: rows 80 m apart (so at least the safe distance), each anywhere 150 m either side
    angles = data.draw(st.lists(st.floats(0, 2 * np.pi), min_size=n, max_size=n))
    starts = np.array([[200 + 150 * np.cos(a), 100 + 80 * k, 80.0 + 5 * k] for k, a in enumerate(angles)])
    legs, trajs = _fly(homes, starts)
    assert least_separation_above_ground(trajs, np.zeros(n)) >= SAFE_M
    end = trajs[0].t_s[-1]
    for tr, s in zip(trajs, starts):
        assert np.isclose(tr.t_s[-1], end) and np.allclose(tr.position_enu_m[-1], s, atol=1e-6)
        v = np.linalg.norm(tr.velocity_enu_mps[:, :2], axis=1)
        assert v.max() <= TRANSFER_ACROSS[0] + 1e-6
        assert tr.velocity_enu_mps[:, 2].max() <= TRANSFER_UP[0] + 1e-6
        assert -tr.velocity_enu_mps[:, 2].min() <= TRANSFER_DOWN[0] + 1e-6


def test_vehicles_far_apart_climb_together_and_close_ones_one_after_another():
    starts = np.array([[0.0, 400.0, 60.0], [300.0, 400.0, 60.0]])
    far, _ = _fly(np.array([[0.0, 0.0], [300.0, 0.0]]), starts)
    assert [l[0].t0_s for l in far] == [0.0, 0.0]  # their ways never come close: together
    near, trajs = _fly(np.array([[0.0, 0.0], [5.0, 0.0]]), starts[::-1])  # their ways cross
    assert near[1][0].t0_s > 0 and near[0][0].b[2] - near[1][0].b[2] >= SAFE_M
    # the second climbs only once the first is NEAR_GROUND_M + safe higher
    first = trajs[0].position_enu_m[:, 2]
    k = int(np.searchsorted(trajs[0].t_s, near[1][0].t0_s))
    assert first[k] - 10.0 >= NEAR_GROUND_M + SAFE_M
