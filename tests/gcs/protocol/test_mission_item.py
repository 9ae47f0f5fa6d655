"""A mission item as PX4 keeps it: frames in their _INT form, floats as float32 (px4-behaviour.md)."""

import math

from hypothesis import given
from hypothesis import strategies as st

from gcs.protocol.mission_item import MissionItem, int_frame, plain_frame
from gcs.protocol.px4 import MAVLINK as M

FRAMES = [M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT]


def test_frames_come_back_in_their_int_form():
    assert int_frame(M.MAV_FRAME_GLOBAL) == M.MAV_FRAME_GLOBAL_INT
    assert int_frame(M.MAV_FRAME_GLOBAL_RELATIVE_ALT) == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert int_frame(M.MAV_FRAME_MISSION) == M.MAV_FRAME_MISSION
    assert plain_frame(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_FRAME_GLOBAL_RELATIVE_ALT


@given(st.sampled_from(FRAMES), st.floats(-1e4, 1e4, allow_nan=False), st.integers(-900000000, 900000000),
       st.floats(0, 100, allow_nan=False))
def test_an_item_is_kept_as_itself_after_px4s_round_trip(frame, z, x, p2):
    item = MissionItem(M.MAV_CMD_NAV_WAYPOINT, frame, (0.0, p2, 0.0, math.nan), x, 85000000, z)
    assert item.kept_as(item.as_px4_returns())


def test_a_different_command_frame_family_coordinate_or_altitude_is_not_kept():
    a = MissionItem(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0.0, 2.0, 0.0, math.nan), 473977420, 85455940, 30.0)
    from dataclasses import replace

    assert a.kept_as(replace(a, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
    for other in (replace(a, command=M.MAV_CMD_NAV_LAND), replace(a, frame=M.MAV_FRAME_GLOBAL_INT),
                  replace(a, x=a.x + 1), replace(a, z=30.01), replace(a, params=(0.0, 3.0, 0.0, math.nan))):
        assert not a.kept_as(other)
