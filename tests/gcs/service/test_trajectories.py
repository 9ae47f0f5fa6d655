"""The trajectories a service keeps from the bus: bounded in count, points and age, the excess refused and
counted; its own retained ones due for clearing once they are over."""

from collections import Counter

import numpy as np

from gcs.service.deconflict import TrajectoryMessage, least_delay
from gcs.service.trajectories import EXPIRED_AFTER_S, OtherFleetsTrajectories, OwnRetainedTrajectories

NOW = 2_000_000_000.0


def _msg(fleet: str, plan_id: str, points: int, start: float = NOW, step_s: float = 1.0) -> TrajectoryMessage:
    t = [start + k * step_s for k in range(points)]
    return TrajectoryMessage(fleet=fleet, id=plan_id, t_unix_s=t,
                             lla=[(47.38 + k * 1e-5, 8.52, 500.0) for k in range(points)])


def _store(tracks: int, points: int, clock):
    counters = Counter()
    return OtherFleetsTrajectories(tracks, points, counters, clock), counters


def test_the_store_refuses_and_counts_what_passes_its_count_of_trajectories():
    store, counters = _store(3, 10_000, lambda: NOW)
    kept = [store.put(_msg("x", f"p{k}", 10)) for k in range(5)]
    assert kept == [True, True, True, False, False]
    assert store.names() == ["x/p0", "x/p1", "x/p2"] and counters["other_trajectories_refused_full"] == 2
    assert store.put(_msg("x", "p1", 20))  # a new version of a kept one takes its place
    assert store.points == 40


def test_the_store_refuses_what_passes_its_points_and_frees_them_when_one_is_cleared():
    store, counters = _store(100, 250, lambda: NOW)
    assert store.put(_msg("x", "a", 200))
    assert not store.put(_msg("y", "b", 100)) and counters["other_trajectories_refused_full"] == 1
    store.drop("x", "a")
    assert store.points == 0 and store.put(_msg("y", "b", 100))


def test_a_trajectory_over_is_refused_and_a_kept_one_is_forgotten_once_over():
    clock = [NOW]
    store, counters = _store(10, 1000, lambda: clock[0])
    assert not store.put(_msg("x", "old", 10, start=NOW - EXPIRED_AFTER_S - 20))
    assert store.put(_msg("x", "soon", 10, start=NOW))
    clock[0] = NOW + 9 + EXPIRED_AFTER_S + 1
    assert store.current() == [] and store.points == 0 and counters["other_trajectories_expired"] == 2


def test_kept_trajectories_are_compact_read_only_arrays_that_the_deconfliction_reads():
    store, _ = _store(10, 1000, lambda: NOW)
    store.put(_msg("x", "a", 50))
    kept = store.current()[0]
    assert kept.t_unix_s.dtype == float and kept.lla.shape == (50, 3) and not kept.lla.flags.writeable
    own = _msg("y", "b", 50)
    delay, conflict = least_delay([(np.asarray(own.t_unix_s), np.asarray(own.lla))], [kept], 30.0, 0.0)
    assert delay is None and conflict.fleet == "x" and conflict.distance_m < 1.0


def test_own_trajectories_are_due_for_clearing_once_over_and_only_once():
    clock = [NOW]
    own = OwnRetainedTrajectories(lambda: clock[0])
    own.published("fm2gcs/f/trajectories/a", NOW + 100)
    own.published("fm2gcs/f/trajectories/b", NOW + 1000)
    assert own.due() == []
    clock[0] = NOW + 100 + EXPIRED_AFTER_S + 1
    assert own.due() == ["fm2gcs/f/trajectories/a"] and own.due() == []
