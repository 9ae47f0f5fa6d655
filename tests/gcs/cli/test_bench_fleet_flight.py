"""``fm2gcs bench fleet-flight``, the hundred's flight as a user runs it, here shorter: twelve vehicles in two
rows of a field, a block 60 m apart 250 m north at 8x. The bench flies the hundred (README)."""

import json
import subprocess
import sys


def test_a_field_of_twelve_flies_the_preflights_spread_out_and_the_tlog_leaves_all_down(tmp_path):
    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "gcs.cli.main", "bench", "fleet-flight", "--vehicles", "12", "--speed",
                          "8", "--goal", "47.3999,8.5456,40", "--out", str(out), "--json"],
                         capture_output=True, text=True, timeout=400)
    assert run.returncode == 0, run.stderr[-3000:]
    row = json.loads(run.stdout)
    assert row["fly_exit"] == 0 and row["aborted"] is None, row
    assert row["all_landed_disarmed"] and row["tlog_disarmed_on_the_ground"] == 12, row
    assert row["reused_preflight_spread_out"], row  # flown from the hover points, not searched again
    assert row["min_separation_m"] >= 30.0 and row["max_tracking_error_m"] <= 15.0, row
    assert row["cycles"] > 0 and row["spread_out_s"] > 0 and row["station_peak_rss_mb"] > 0, row
    assert (out / "flight.tlog").stat().st_size > 0
