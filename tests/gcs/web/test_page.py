"""``fm2gcs web`` as a user runs it next to ``fm2gcs serve`` (real mosquitto, the simulator, the service and the
web server each in its own process), looked at in a real headless Chromium: the login, three vehicle markers
that move with the simulator, a plan's trajectory, the hold button's answer, a flight's tracks over the
hillshade of its ground, a no-fly zone a replan brings, and its abort button; a screenshot of each state in the test's folder. And every field a browser sends is checked."""

import asyncio
import json
import time
import urllib.error
import urllib.request

from selenium.webdriver.common.by import By

from tests.gcs.conftest import sim_process
from tests.gcs.service.conftest import free_tcp_port, free_udp_port, serve_process
from tests.gcs.service.test_broker_security import USERS, secured  # noqa: F401 (a fixture)
from tests.gcs.service.test_serve import _ask, _client
from tests.processes import fm2gcs, stop_all
from tests.sim.conftest import as_sim_args, fast_descent_args, offboard_loss_after_a_wall_second

FLEET = "web"
PASSWORD = "correct horse battery"
SPEED = 10.0
ZURICH_DEM, ZURICH_ZONES = "tests/data/zurich_srtm_1arcsec.tif", "tests/data/zurich_nofly.geojson"
ZURICH_HOME, ZURICH_GOAL = (47.397742, 8.545594), [47.3977, 8.5640, 40]


def _http(url: str, data: bytes | None = None, headers: dict | None = None) -> tuple[int, bytes, dict]:
    req = urllib.request.Request(url, data=data, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=20) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as e:
        return e.code, e.read(), dict(e.headers)


def _stats(d) -> dict:
    return d.execute_script("return window.fm2gcsStats") or {}


def _until(d, predicate, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        s = _stats(d)
        if predicate(s):
            return s
        time.sleep(0.2)
    raise AssertionError(f"the page never showed {what}: {_stats(d)}")


def _snapshot(d) -> dict:
    return d.execute_script("return fetch('/api/snapshot').then(r => r.json())")


def test_the_page_shows_the_fleet_its_ground_and_zones_moves_with_it_and_sends_its_commands(broker, browser, tmp_path):
    """One service over Zurich (``fm2gcs serve --dem --zones``, the README's real-ground scenario): the login,
    three vehicles, a plan's trajectory, the hold button; then a ``fly`` request with ``goal_geo``: the page
    draws the SRTM's hillshade, the hospital's no-fly zone and the formation flying around it (the screenshot
    ``zurich.png`` is the README's), a zone a replan brings; its abort button lands them, each trail the way
    it moved."""
    port, web_port = free_udp_port(), free_tcp_port()
    sim = sim_process("--vehicles", "3", "--speed", str(SPEED), "--preflight-s", "0.5", *fast_descent_args(),
                      "--home", f"{ZURICH_HOME[0]},{ZURICH_HOME[1]},0", "--spacing", "30", "--dem", ZURICH_DEM,
                      *as_sim_args(offboard_loss_after_a_wall_second(SPEED)),
                      "--gcs-port-base", "0", "--gcs-remote", str(port),
                      "--no-api-link")
    svc = serve_process(broker.port, port, FLEET, "--speed", str(SPEED), "--rate", "60", "--runs-dir",
                        str(tmp_path / "runs"), "--endurance-s", "1500", "--dem", ZURICH_DEM, "--zones", ZURICH_ZONES)
    (tmp_path / "web.pass").write_text(PASSWORD + "\n")
    web = fm2gcs("web", "--fleet", FLEET, "--listen", f"127.0.0.1:{web_port}", "--password-file",
                 str(tmp_path / "web.pass"), "--broker-port", str(broker.port))
    base = f"http://127.0.0.1:{web_port}"
    shots = tmp_path / "screenshots"
    shots.mkdir()
    try:
        web.started("the page is at", 30, "fm2gcs web")
        # without the login nothing but the page and the login form
        assert _http(f"{base}/api/snapshot")[0] == 401 and _http(f"{base}/ws")[0] == 401
        assert _http(f"{base}/api/command", b'{"fleet": "web", "action": "land", "vehicle": 1}',
                     {"X-FM2GCS": "1"})[0] == 401
        assert _http(f"{base}/login", b"password=guess")[0] == 401
        browser.get(base + "/")
        browser.save_screenshot(str(shots / "0-login.png"))
        browser.find_element(By.ID, "password").send_keys(PASSWORD)
        browser.find_element(By.CSS_SELECTOR, "#login-form button").click()
        s = _until(browser, lambda s: s.get("vehicles") == 3 and s.get("ageS") is not None and s["ageS"] < 1.0, 60,
                   "three vehicles with a fresh state")
        assert s["frames"] > 0
        browser.save_screenshot(str(shots / "1-vehicles.png"))
        # a plan's trajectory, published by the service, drawn dashed
        asyncio.run(_ask_plan(broker.port))
        _until(browser, lambda s: s.get("trajectories", 0) >= 1, 60, "the plan's trajectory")
        browser.save_screenshot(str(shots / "2-plan.png"))
        # the hold button (enabled once the service answered this login): a confirmation, then its answer
        hold = "button[data-action='hold'][data-vehicle='2']"
        _until(browser, lambda s: browser.execute_script(f"return !document.querySelector(\"{hold}\").disabled"), 30,
               "the hold button enabled")
        browser.find_element(By.CSS_SELECTOR, hold).click()
        browser.switch_to.alert.accept()
        _until_text(browser, "answer", "hold vehicle 2: result", 30)
        browser.save_screenshot(str(shots / "3-hold.png"))
        # a flight to a place: under the tracks the ground it flies over (its hillshade) and the hospital's zone
        asyncio.run(_ask_fly_to(broker.port, ZURICH_GOAL))
        _until(browser, lambda s: s.get("groundsShown") == 1 and s.get("zones") == 1, 120, "Zurich's ground and its zone")
        (zone,) = _snapshot(browser)["fleets"][FLEET]["map"]["zones"]
        assert zone["name"] == "hospital (no-fly)" and zone["kind"] == "exclusion", zone
        start = {v["sysid"]: (v["lat_deg"], v["lon_deg"]) for v in _snapshot(browser)["fleets"][FLEET]["vehicles"]}
        _until_moved(browser, start, 250.0, 300)  # well on its way, beside the hospital (bounded: a busy machine is slower)
        browser.save_screenshot(str(shots / "zurich.png"))
        snap = _snapshot(browser)["fleets"][FLEET]
        east = [v["lon_deg"] for v in snap["vehicles"]]
        assert min(east) > ZURICH_HOME[1] + 0.002, east  # they flew east, towards the goal
        # a no-fly zone a replan brings, off the route (to the south of it)
        south, west, north, east = snap["map"]["bounds_deg"]
        asyncio.run(_ask_zone(broker.port, south + 0.15 * (north - south), west + 0.6 * (east - west)))
        _until(browser, lambda s: s.get("zones") == 2, 30, "the replan's no-fly zone beside the hospital's")
        browser.save_screenshot(str(shots / "4-flying.png"))
        browser.find_element(By.XPATH, "//button[starts-with(text(), 'abort ')]").click()
        browser.switch_to.alert.accept()
        # taken at once; its result comes once everyone is down, which may be after the page's 15 s
        _until_text(browser, "answer", ("abort flight f1: result", "abort flight f1: accepted"), 30)
        _until_text(browser, "progress", "f1 error", 240)  # the flight's result: aborted, everyone down
        browser.save_screenshot(str(shots / "5-aborted.png"))
        snap = _snapshot(browser)["fleets"][FLEET]
        assert all(v["armed"] is False for v in snap["vehicles"]), snap["vehicles"]
        spans = [max(abs(p[0] - t[0][0]) * 110540 + abs(p[1] - t[0][1]) * 75000 for p in t) for t in snap["trails"].values()]
        assert len(spans) == 3 and min(spans) > 200.0, spans  # each trail holds the way it moved
        assert all(p.stat().st_size > 5000 for p in shots.iterdir())
    finally:
        stop_all(web, svc, sim)


def _until_text(d, element_id: str, text: str | tuple[str, ...], timeout_s: float) -> None:
    """Until the element's text holds ``text`` (or one of them)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if any(t in d.find_element(By.ID, element_id).text for t in ((text,) if isinstance(text, str) else text)):
            return
        time.sleep(0.2)
    raise AssertionError(f"#{element_id} never said {text!r}: {d.find_element(By.ID, element_id).text!r}")


def _until_moved(d, start: dict, metres: float, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        now = {v["sysid"]: (v["lat_deg"], v["lon_deg"]) for v in _snapshot(d)["fleets"][FLEET]["vehicles"]}
        moved = [abs(now[k][0] - start[k][0]) * 110540 + abs(now[k][1] - start[k][1]) * 75000 for k in start]
        if min(moved) > metres:
            return
        time.sleep(0.5)
    raise AssertionError(f"the markers did not move {metres} m")


async def _ask_plan(port: int) -> None:
    async with _client(port, "planner") as c:
        await _ask(c, {"id": "p1", "action": "plan", "scenario": "paper", "start": [30, 40, 25], "goal": [112, 40, 30]},
                   b"p1", FLEET)


async def _ask_zone(port: int, lat: float, lon: float) -> None:
    zone = {"type": "Feature", "properties": {"name": "pond", "radius_m": 40.0},
            "geometry": {"type": "Point", "coordinates": [lon, lat]}}
    async with _client(port, "pilot") as c:
        await _ask(c, {"id": "z1", "action": "replan", "flight": "f1", "zone": zone}, b"z1", FLEET)


def test_every_field_a_browser_sends_is_checked():
    from gcs.web.server import check_command

    fleets = ("web",)
    assert check_command({"fleet": "web", "action": "land", "vehicle": 3}, fleets) == ("web", {"action": "land", "vehicle": 3})
    assert check_command({"fleet": "web", "action": "abort", "flight": "f1"}, fleets)[1] == {"action": "abort", "flight": "f1"}
    for bad in ([], "land", {"fleet": "other", "action": "land", "vehicle": 1}, {"fleet": "web", "action": "arm", "vehicle": 1},
                {"fleet": "web", "action": "land", "vehicle": True}, {"fleet": "web", "action": "land", "vehicle": "1"},
                {"fleet": "web", "action": "land", "vehicle": 0}, {"fleet": "web", "action": "land", "vehicle": 1.0},
                {"fleet": "web", "action": "land", "vehicle": 1, "extra": 1}, {"fleet": "web", "action": "abort", "flight": "f#1 x"},
                {"fleet": "web", "action": "abort", "flight": ""}, {"fleet": "web", "action": "hold", "vehicle": 1, "flight": "f"},
                {"fleet": "we+b", "action": "land", "vehicle": 1}):
        try:
            check_command(bad, fleets)
        except ValueError:
            continue
        raise AssertionError(f"accepted {bad!r}")


def test_a_telemetry_only_login_sees_the_fleet_with_its_buttons_disabled(secured, browser, tmp_path):
    """Under the README's ACL the web server logged in as ``viewer`` reads the fleet, but its requests never
    reach the service: the page shows the vehicles and disables every command button."""
    b, folder = secured
    port, web_port = free_udp_port(), free_tcp_port()
    sim = sim_process("--vehicles", "2", "--speed", "4", "--preflight-s", "0.5", "--gcs-port-base", "0",
                      "--gcs-remote", str(port), "--no-api-link")
    svc = serve_process(b.port, port, "secure", "--broker-username", "gcs", "--broker-password-file",
                        str(folder / "gcs.pass"))
    (folder / "viewer.pass").write_text(USERS["viewer"])
    (folder / "web.pass").write_text(PASSWORD)
    web = fm2gcs("web", "--fleet", "secure", "--listen", f"127.0.0.1:{web_port}", "--password-file",
                 str(folder / "web.pass"), "--broker-port", str(b.port), "--broker-username", "viewer",
                 "--broker-password-file", str(folder / "viewer.pass"))
    try:
        web.started("the page is at", 30, "fm2gcs web")
        browser.get(f"http://127.0.0.1:{web_port}/")
        browser.find_element(By.ID, "password").send_keys(PASSWORD)
        browser.find_element(By.CSS_SELECTOR, "#login-form button").click()
        _until(browser, lambda s: s.get("vehicles") == 2, 60, "two vehicles")
        time.sleep(7.0)  # longer than a status probe may take to be answered
        buttons = browser.execute_script("return [...document.querySelectorAll('#fleets button')].map(b => b.disabled)")
        assert len(buttons) == 6 and all(buttons), buttons
        browser.save_screenshot(str(tmp_path / "viewer.png"))
    finally:
        stop_all(web, svc, sim)


async def _ask_fly_to(port: int, goal_geo: list) -> None:
    async with _client(port, "pilot") as c:
        await _ask(c, {"id": "f1", "action": "fly", "goal_geo": goal_geo}, b"f1", FLEET)
