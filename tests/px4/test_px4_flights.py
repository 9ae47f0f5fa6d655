"""Every flight path on real PX4 SITL (the ``px4`` tier; see conftest.py): ``fm2gcs`` run as a user runs
it against three SIH instances, the vehicles' end checked by ``fm2gcs status`` (a second ground station)."""

import json
import signal
import subprocess
import sys
import time

import pytest

from tests.processes import Started
from tests.px4.conftest import SPEED, layout

pytestmark = pytest.mark.px4
URL = "udpin://0.0.0.0:14550"


def _fm2gcs(*args):
    return [sys.executable, "-m", "gcs.cli.main", *args]


def _all_down(sysids=(1, 2, 3)):
    for sid in sysids:
        st = subprocess.run(_fm2gcs("status", URL, "--sysid", str(sid), "--duration", "1.0"), capture_output=True,
                            text=True, timeout=60)
        assert "disarmed" in st.stdout and "landed ON_GROUND" in st.stdout, st.stdout + st.stderr


def test_mission_upload_and_download_keep_mission_fence_and_rally(px4_instances, tmp_path):
    from tests.gcs.files.test_qgc_plan import QGC_PLAN

    plan = tmp_path / "p.plan"
    plan.write_text(QGC_PLAN if isinstance(QGC_PLAN, str) else json.dumps(QGC_PLAN))
    up = subprocess.run(_fm2gcs("mission", "upload", str(plan), "--to", URL, "--sysid", "2"), capture_output=True,
                        text=True, timeout=120)
    assert up.returncode == 0 and "fence: 5 items uploaded and verified" in up.stdout, up.stdout + up.stderr
    back = tmp_path / "back.plan"
    down = subprocess.run(_fm2gcs("mission", "download", str(back), "--from", URL, "--sysid", "2"),
                          capture_output=True, text=True, timeout=120)
    assert down.returncode == 0, down.stderr
    sent, got = json.loads(plan.read_text()), json.loads(back.read_text())
    assert got["geoFence"] == sent["geoFence"] and got["rallyPoints"] == sent["rallyPoints"]
    assert len(got["mission"]["items"]) == len(sent["mission"]["items"])


@pytest.mark.parametrize("mode", ["offboard", "mission"])
def test_fly_the_readme_line_and_land(px4_instances, tmp_path, mode):
    out = tmp_path / "run"
    run = subprocess.run(_fm2gcs("fly", "--connect", URL, "--goal", "48,40,26", "--speed", f"{SPEED:g}",
                                 "--mode", mode, "--out", str(out)), capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] is None and s["all_landed_disarmed"], s
    _all_down()


def test_sigterm_mid_flight_holds_and_lands_everyone(px4_instances, tmp_path):
    out = tmp_path / "run"
    proc = Started(_fm2gcs("fly", "--connect", URL, "--goal", "48,40,26", "--speed", f"{SPEED:g}", "--out", str(out)))
    proc.started("spreading out to the starts", 120, "the flight")
    time.sleep(5.0)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait_for_line("ABORT", 30) is not None, proc.tail()
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)  # a second one: the safe end goes on
    assert proc.finish(900) == 143, proc.tail()
    s = json.loads((out / "summary.json").read_text())
    assert s["aborted"] == "cancelled (SIGTERM)" and s["end_states"] == ["landed and disarmed"] * 3, s
    _all_down()
