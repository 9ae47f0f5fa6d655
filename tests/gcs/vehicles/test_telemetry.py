"""Telemetry state from messages, without a socket."""

from hypothesis import given, strategies as st

from gcs.protocol.px4 import MAVLINK as M
from gcs.vehicles.telemetry import VehicleTelemetry
from sim.messages import build_statustext_chunks


@given(st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), min_size=1, max_size=200))
def test_statustext_chunks_reassemble(text):
    state = VehicleTelemetry(1)
    msgs = build_statustext_chunks(4, text, 7)
    assert all(len(m.text) <= 50 for m in msgs)
    tx, rx = M.MAVLink(None, 1, 1), M.MAVLink(None)
    for m in msgs:  # through the wire encoding, as a GCS receives them
        state.update(rx.decode(bytearray(m.pack(tx))), 1.0)
    assert [t for _, _, t in state.statustexts] == [text.rstrip("\x00")]
    assert (len(msgs) == 1) == (len(text) <= 50)
