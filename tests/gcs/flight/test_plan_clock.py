"""The spread-out's clock (gcs.flight.plan_clock): held while two vehicles are seen closer than the
stagger keeps them, on again once they are apart, an error when they stop drawing apart."""

import numpy as np
import pytest

from gcs.flight.plan_clock import BRAKE_S, HeldClock, LoopGaps, SpreadStalled, closest_shortfall, heading_to

SPACING = 34.0
NAMES = ["leader", "follower 1"]


class Base:
    def __init__(self):
        self.t = 10.0

    def __call__(self):
        return self.t


def pair(z_low: float, z_high: float) -> np.ndarray:
    return np.array([[0.0, 0.0, z_low], [2.0, 0.0, z_high]])


def test_side_by_side_as_planned_does_not_hold_but_closer_than_planned_does():
    planned = np.array([[0.0, 0.0, 10.0], [5.0, 0.0, 10.0]])
    assert closest_shortfall(planned + [[0, 0, 0], [-0.3, 0, 0]], planned, SPACING)[0] < 0  # within the slack
    short, a, b = closest_shortfall(planned + [[0, 0, 0], [-2.0, 0, 0]], planned, SPACING)
    assert short > 0 and {a, b} == {0, 1}


def test_a_vehicle_climbing_into_the_one_above_holds_the_plan_until_they_are_apart():
    base, clock = Base(), None
    clock = HeldClock(base)
    planned = pair(20.0, 70.0)  # the plan has them 50 m apart
    clock.guard(pair(20.0, 60.0), planned, SPACING, 0.0, NAMES)
    assert clock.rate == 1.0
    base.t += 1.0
    clock.guard(pair(30.0, 62.0), planned, SPACING, 1.0, NAMES)  # 32 m: inside the stagger's spacing
    assert clock.rate == 0.0
    held_at = clock.now()
    base.t += 2.0
    assert clock.now() == held_at  # stopped
    clock.guard(pair(30.0, 64.2), planned, SPACING, 3.0, NAMES)  # 34.2: not yet 0.5 m outside
    assert clock.rate == 0.0
    clock.guard(pair(30.0, 65.0), planned, SPACING, 4.0, NAMES)
    assert clock.rate == 1.0
    base.t += 1.0
    assert clock.now() == pytest.approx(held_at + 1.0)
    assert clock.held_s == pytest.approx(2.0) and clock.holds == 1


def test_a_hold_in_which_nobody_draws_apart_ends_the_flight():
    base = Base()
    clock = HeldClock(base)
    planned = pair(20.0, 70.0)
    clock.guard(pair(30.0, 60.0), planned, SPACING, 0.0, NAMES)
    for s in range(1, 20):
        base.t += 1.0
        clock.guard(pair(30.0, 60.0 + 0.4 * s / 20), planned, SPACING, float(s), NAMES)
    base.t += 2.0
    with pytest.raises(SpreadStalled, match="leader and follower 1 to draw apart"):
        clock.guard(pair(30.0, 60.4), planned, SPACING, 21.0, NAMES)


def test_a_vehicle_headed_inside_the_spacing_holds_the_plan_before_it_is_there():
    """37 m apart, the lower one climbing at 2.5 m/s: the positions alone go on; where the climb takes it
    before the guard sees it again and it has braked (0.6 s + BRAKE_S) holds the plan. Once it has stopped,
    it goes on; one that climbs away from the other is judged by where it is."""
    base = Base()
    clock = HeldClock(base)
    planned, flown = pair(20.0, 70.0), pair(27.0, 64.0)
    still, climbing = np.zeros((2, 3)), np.array([[0.0, 0.0, 2.5], [0.0, 0.0, 0.0]])
    run_on = np.full(2, 0.6 + BRAKE_S)
    clock.guard(flown, planned, SPACING, 0.0, NAMES, heading_to(flown, climbing, run_on))
    assert clock.rate == 0.0
    base.t += 1.0
    clock.guard(flown, planned, SPACING, 1.0, NAMES, heading_to(flown, still, run_on))
    assert clock.rate == 1.0
    away = np.array([[0.0, 0.0, -2.5], [0.0, 0.0, 0.0]])
    clock.guard(pair(31.0, 64.0), planned, SPACING, 2.0, NAMES, heading_to(pair(31.0, 64.0), away, run_on))
    assert clock.rate == 0.0  # 33 m: inside, wherever it is headed


def test_the_guards_period_is_the_longest_recent_gap_of_its_loop():
    wall = Base()
    gaps = LoopGaps(0.06, keep=3, wall=wall)
    for dt in (0.06, 0.35, 0.06, 0.06):
        wall.t += dt
        seen = gaps.tick()
    assert seen == pytest.approx(0.35)  # a stall three turns ago is still in the window
    wall.t += 0.06
    assert gaps.tick() == pytest.approx(0.06)


def test_two_vehicles_both_low_hold_nothing_but_one_climbing_into_another_does():
    """Crossing low to under their starts, two vehicles a little closer than planned are not held for (no
    separation is asked below 12 m, and a hold would only jerk their setpoints); once one of them is high,
    the same shortfall holds."""
    planned = np.array([[0.0, 0.0, 10.0], [5.0, 0.0, 10.0]])
    flown = planned + [[0, 0, 0], [-2.0, 0, 0]]
    assert closest_shortfall(flown, planned, SPACING, np.array([True, True]))[0] == -np.inf
    assert closest_shortfall(flown, planned, SPACING, np.array([True, False]))[0] > 0
    clock = HeldClock(Base())
    clock.guard(flown, planned, SPACING, 0.0, NAMES, low=np.array([True, True]))
    assert clock.rate == 1.0
    clock.guard(flown, planned, SPACING, 0.0, NAMES, low=np.array([False, True]))
    assert clock.rate == 0.0


def test_the_shortfall_of_a_hundred_is_the_every_pair_one_wherever_a_hold_looks_at_it():
    """A hundred vehicles seen anywhere about their setpoints: the k-d tree's pairs give the shortfall of the
    every-pair measure wherever it is above -RELEASE_M (the hold's thresholds), and at most -RELEASE_M
    where that one is."""
    from gcs.flight.plan_clock import PLANNED_SLACK_M, RELEASE_M
    from planner.metrics import pairwise_distances

    rng = np.random.default_rng(3)
    for trial in range(200):
        planned = rng.uniform(0, 150, (100, 3))
        flown = planned + rng.normal(0, 6.0, (100, 3))
        low = rng.uniform(size=100) < 0.2
        bound = np.minimum(pairwise_distances(planned) - PLANNED_SLACK_M, SPACING)
        every = bound - pairwise_distances(flown)
        every[np.outer(low, low)] = -np.inf
        np.fill_diagonal(every, -np.inf)
        short, a, b = closest_shortfall(flown, planned, SPACING, low)
        if every.max() > -RELEASE_M:
            assert short == pytest.approx(every.max()) and every[a, b] == pytest.approx(short), trial
        else:
            assert short <= -RELEASE_M, trial
