"""The flown map's fast position reader against pymavlink's full one, on the real logs and on broken ones."""

from pathlib import Path

import numpy as np
import pytest

import gcs.vehicles.tlog_positions as tp
from gcs.errors import GcsError
from gcs.vehicles.tlog import read_tlog

DATA = Path(__file__).resolve().parents[2] / "data"


def _every_frame(path) -> dict[int, np.ndarray]:
    """GLOBAL_POSITION_INT per system id, every frame decoded by pymavlink (the slow way)."""
    out: dict[int, list] = {}
    for _, m in read_tlog(path):
        if m.get_type() == "GLOBAL_POSITION_INT":
            out.setdefault(m.get_srcSystem(), []).append((m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0))
    return {k: np.array(v) for k, v in sorted(out.items())}


def _same(a, b) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("name", ["px4_sitl_offboard_mission.tlog", "px4_sitl_three_vehicles.tlog",
                                  "px4_2014_bench_heartbeat_aau.tlog",
                                  "ardupilot_real_quad_dronekit_flight_replay.tlog"])  # radio log: corrupt frames
def test_the_positions_are_those_every_frame_decoded_gives(name):
    fast = tp.tlog_positions(DATA / name)
    assert _same(fast, _every_frame(DATA / name))
    if name == "px4_sitl_three_vehicles.tlog":
        assert sorted(fast) == [1, 2, 3] and min(len(v) for v in fast.values()) > 600


def test_a_clean_log_is_read_without_the_full_reader(monkeypatch):
    def refused(path):
        raise AssertionError("the full reader was used on a clean log")

    monkeypatch.setattr(tp, "read_tlog", refused)
    assert len(tp.tlog_positions(DATA / "px4_sitl_three_vehicles.tlog")) == 3


def test_a_bad_crc_drops_that_position_and_a_torn_log_falls_back(tmp_path):
    data = bytearray((DATA / "px4_sitl_offboard_mission.tlog").read_bytes())
    whole = tp.tlog_positions(DATA / "px4_sitl_offboard_mission.tlog")[1]
    # the first GLOBAL_POSITION_INT record: flip a byte of its payload (its CRC no longer holds)
    i = 0
    while True:
        f = i + 8
        length = 12 + data[f + 1] + (13 if data[f + 2] & 1 else 0)
        if data[f + 7] == 33 and data[f + 8] == 0 and data[f + 9] == 0:
            break
        i = f + length
    data[f + 14] ^= 0xFF
    (tmp_path / "crc.tlog").write_bytes(bytes(data))
    flipped = tp.tlog_positions(tmp_path / "crc.tlog")
    assert len(flipped[1]) == len(whole) - 1 and np.array_equal(flipped[1], whole[1:])
    assert _same(flipped, _every_frame(tmp_path / "crc.tlog"))
    (tmp_path / "torn.tlog").write_bytes(bytes(data[:-5]) + b"\x00" * 3 + bytes(data[:4000]))
    assert _same(tp.tlog_positions(tmp_path / "torn.tlog"), _every_frame(tmp_path / "torn.tlog"))
    with pytest.raises(GcsError, match="no such telemetry log"):
        tp.tlog_positions(tmp_path / "none.tlog")
