"""``fm2gcs status`` and ``fm2gcs mission`` as a user runs them: separate processes, real UDP."""

import copy
import json
import subprocess
import sys

import pytest

from gcs.files.qgc_plan import load_plan
from tests.gcs.files.test_qgc_plan import QGC_PLAN
from tests.gcs.conftest import sim_listen_ports, sim_process
from tests.sim.conftest import free_udp_port


def _fm2gcs(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def sim_one():
    proc = sim_process("--vehicles", "1", "--preflight-s", "0.3", "--gcs-port-base", "0",
                       "--gcs-remote", str(free_udp_port()), "--api-port-base", "0", "--api-remote-base",
                       str(free_udp_port()))
    ports = sim_listen_ports(proc)
    yield f"udpout://127.0.0.1:{ports[0]}"
    proc.terminate()
    proc.wait(timeout=10)


def test_status_shows_one_screen(sim_one):
    out = _fm2gcs("status", sim_one, "--duration", "1.0")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "vehicle 1 on udpout://127.0.0.1" in text and "LINK OK" in text
    assert "mode HOLD" in text and "disarmed" in text and "landed ON_GROUND" in text
    assert "m AMSL" in text and "GPS fix 3" in text and "home 47.39774" in text


def test_mission_upload_and_download_plan_files(sim_one, tmp_path):
    src = tmp_path / "in.plan"
    src.write_text(json.dumps(QGC_PLAN))
    up = _fm2gcs("mission", "upload", str(src), "--to", sim_one)
    assert up.returncode == 0, up.stderr
    assert "mission: 3 items uploaded and verified" in up.stdout and "fence: 5 items" in up.stdout
    dst = tmp_path / "out.plan"
    down = _fm2gcs("mission", "download", str(dst), "--from", sim_one)
    assert down.returncode == 0, down.stderr
    a, b = load_plan(src), load_plan(dst)
    for x, y in zip(a.mission + a.fence + a.rally, b.mission + b.fence + b.rally):
        assert x.kept_as(y)
    assert len(b.mission) == 3 and len(b.fence) == 5 and len(b.rally) == 1


def test_a_first_waypoint_beyond_mis_dist_1wp_is_refused_before_anything_is_sent(sim_one, tmp_path):
    far = copy.deepcopy(QGC_PLAN)
    for item in far["mission"]["items"][:2]:
        item["params"][4] += 0.2  # 22 km north: beyond PX4's MIS_DIST_1WP of 10 km
    src = tmp_path / "far.plan"
    src.write_text(json.dumps(far))
    up = _fm2gcs("mission", "upload", str(src), "--to", sim_one)
    assert up.returncode == 2 and up.stderr.count("\n") == 1, up.stderr
    assert "vehicle 1: the first waypoint is 22" in up.stderr and "MIS_DIST_1WP of 10000 m" in up.stderr
    down = _fm2gcs("mission", "download", str(tmp_path / "held.plan"), "--from", sim_one)
    assert down.returncode == 0 and load_plan(tmp_path / "held.plan").fence == []  # nothing was sent


def test_cli_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.plan"
    bad.write_text("{")
    for args in (("mission", "upload", str(bad), "--to", "udpout://127.0.0.1:9"),
                 ("status", "tcp://x:1"),
                 ("mission", "upload", str(tmp_path / "none.plan"), "--to", "udpout://127.0.0.1:9")):
        out = _fm2gcs(*args)
        assert out.returncode == 2 and out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr


def test_no_vehicle_is_a_one_line_timeout():
    port = free_udp_port()
    out = _fm2gcs("status", f"udpin://127.0.0.1:{port}", "--connect-timeout", "1")
    assert out.returncode == 2 and "no heartbeat from any vehicle" in out.stderr and out.stderr.count("\n") == 1


def test_sim_given_port_base_0_listens_on_ports_the_os_chose_and_says_which():
    """A test (or a user running several simulators) asks for port base 0: every link is bound to a free port
    the OS chose when binding (no port picked beforehand that another process can take meanwhile), and the
    simulator prints them; each answers a heartbeat there."""
    proc = sim_process("--vehicles", "3", "--preflight-s", "0.3", "--gcs-port-base", "0",
                       "--gcs-remote", str(free_udp_port()), "--api-port-base", "0", "--api-remote-base",
                       str(free_udp_port()))
    try:
        gcs, api = sim_listen_ports(proc, "GCS"), sim_listen_ports(proc, "API")
        assert len(gcs) == len(api) == 3 and len(set(gcs + api)) == 6 and 0 not in gcs + api, proc.tail()
        for sysid, port in enumerate(gcs, start=1):
            out = _fm2gcs("status", f"udpout://127.0.0.1:{port}", "--duration", "0.5")
            assert out.returncode == 0 and f"vehicle {sysid} on udpout://127.0.0.1:{port}" in out.stdout, out.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_sim_without_the_api_link_opens_only_the_gcs_link_and_says_so():
    """``--no-api-link``: each vehicle binds only its GCS link (the API link's streams would go to a port no
    one reads) and says "API link none"; the GCS link answers."""
    proc = sim_process("--vehicles", "2", "--preflight-s", "0.3", "--gcs-port-base", "0",
                       "--gcs-remote", str(free_udp_port()), "--no-api-link")
    try:
        gcs, api = sim_listen_ports(proc, "GCS"), sim_listen_ports(proc, "API")
        assert len(gcs) == 2 and api == [] and proc.stdout_text.count("API link none") == 2, proc.tail()
        out = _fm2gcs("status", f"udpout://127.0.0.1:{gcs[0]}", "--duration", "0.5")
        assert out.returncode == 0 and f"vehicle 1 on udpout://127.0.0.1:{gcs[0]}" in out.stdout, out.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=10)
