"""bench swarm's machine reference: what a run's planner figures are read against."""

from gcs.cli.bench_swarm import _reference_line, machine_reference


def test_the_machine_reference_times_a_march_and_a_python_loop():
    ref = machine_reference(reps=2)
    assert set(ref) == {"march_4000_cells_ms", "python_loop_ms"}
    # a 4000-cell first-order march and 10^6 additions: well above a timer's resolution, well below a second
    assert 0.05 < ref["march_4000_cells_ms"] < 1000 and 1 < ref["python_loop_ms"] < 1000
    assert "4000-cell march" in _reference_line("at the start", ref)
