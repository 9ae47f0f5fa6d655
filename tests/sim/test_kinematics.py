import math

import pytest
from hypothesis import given, strategies as st

from sim.kinematics import Battery, KinematicLimits, KinematicState, MotionTarget, step

LIM = KinematicLimits()


def fly(state, target, seconds, dt=0.02, **kw):
    speeds = []
    for _ in range(int(seconds / dt)):
        state = step(state, target, LIM, dt, **kw)
        speeds.append(math.hypot(state.vn_mps, state.ve_mps))
    return state, speeds


def test_reaches_a_position_within_limits():
    s0 = KinematicState(d_m=-10.0, on_ground=False)
    s, speeds = fly(s0, MotionTarget(position_ned_m=(100.0, 50.0, -20.0)), 40)
    assert math.dist((s.n_m, s.e_m, s.d_m), (100, 50, -20)) < 0.1
    assert max(speeds) <= LIM.max_h_speed_mps + 1e-9
    acc = [abs(b - a) / 0.02 for a, b in zip(speeds, speeds[1:])]
    assert max(acc) <= LIM.max_h_acc_mps2 + 1e-6


def test_climb_and_descent_rates():
    s0 = KinematicState(on_ground=True)
    s, _ = fly(s0, MotionTarget(position_ned_m=(0, 0, -100.0)), 5)
    assert -s.vd_mps == pytest.approx(LIM.max_up_mps, abs=1e-6) and not s.on_ground
    s, _ = fly(s, MotionTarget(position_ned_m=(0, 0, 50.0)), 3)
    assert s.vd_mps == pytest.approx(LIM.max_down_mps, abs=1e-6)


def test_ground_contact_stops_the_fall():
    s, _ = fly(KinematicState(d_m=-2.0, on_ground=False), MotionTarget(velocity_ned_mps=(3.0, 0, 1.5)), 4)
    assert s.on_ground and s.d_m == 0.0 and s.vd_mps == 0.0


def test_velocity_feed_forward_is_tracked():
    s, _ = fly(KinematicState(d_m=-10, on_ground=False), MotionTarget(velocity_ned_mps=(2.0, -1.0, 0.0)), 5)
    assert s.vn_mps == pytest.approx(2.0) and s.ve_mps == pytest.approx(-1.0)


@given(st.floats(-math.pi, math.pi))
def test_yaw_turns_at_most_the_yaw_rate(yaw):
    s0 = KinematicState(d_m=-5, on_ground=False)
    s = step(s0, MotionTarget(yaw_rad=yaw), LIM, 0.1)
    assert abs(s.yaw_rad) <= math.radians(LIM.max_yaw_rate_dps) * 0.1 + 1e-9


def test_battery_drains_faster_armed():
    b = Battery()
    assert b.drain(60, True).remaining < b.drain(60, False).remaining < 1.0
    assert Battery(0.0).voltage_v == pytest.approx(14.0)
