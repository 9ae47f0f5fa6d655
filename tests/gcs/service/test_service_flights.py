"""Flights asked of ``fm2gcs serve`` over the bus: a real mosquitto, the simulator and the service in their
own processes, an independent aiomqtt client asking; each ending checked from what the service published
and, at the end, from the vehicles themselves (``fm2gcs status``, a second ground station)."""

import asyncio
import json
import subprocess
import sys
import time

import pytest

from gcs.flight.placement import DEFAULT_ORIGIN, homes_under_start
from gcs.jobs.flights import plan_case
from gcs.protocol.geo import EnuFrame
from tests.gcs.conftest import sim_process
from tests.gcs.service.conftest import free_udp_port, serve_process
from tests.processes import stop_all
from tests.sim.conftest import as_sim_args, fast_descent_args, offboard_loss_after_a_wall_second
from tests.gcs.service.test_serve import REPLIES, _ask, _client, _json, _until

FLEET = "air"
SHORT_GOAL = [48, 40, 26]
NEW_GOAL = [58, 30, 28]
SPEED = 10.0


@pytest.fixture
def flying_fleet(broker, tmp_path):
    """(broker, serve process, MAVLink port, runs dir) with three simulated vehicles at 10x under the start;
    the flights are Case 1 (72 s of flight, 7 s of wall time).

    COM_OF_LOSS_T is scaled with the speed: PX4's 1 s is simulated time, 0.1 s of wall time at 10x, and
    two flights on two cores (CI) sometimes let one setpoint gap pass that; a real vehicle gives the
    ground station 1 s of wall time, and so does this one. Offboard loss itself is flown in tests/sim/test_pymavlink_client.py."""
    home = homes_under_start(plan_case("case1", tuple(SHORT_GOAL)), DEFAULT_ORIGIN)[0]
    port = free_udp_port()
    sim = sim_process("--vehicles", "3", "--speed", str(SPEED), "--preflight-s", "0.5", *fast_descent_args(),
                      "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_amsl_m}", "--spacing", "5",
                      *as_sim_args(offboard_loss_after_a_wall_second(SPEED)),
                      "--gcs-port-base", "0", "--gcs-remote", str(port),
                      "--no-api-link")
    runs = tmp_path / "runs"
    svc = serve_process(broker.port, port, FLEET, "--speed", str(SPEED), "--rate", "60", "--runs-dir", str(runs),
                        "--endurance-s", "1500")  # the simulator's battery
    yield broker, svc, port, runs
    print("service", svc.tail(), sep="\n")  # shown when a test fails
    stop_all(svc, sim)


def _answers(corr: bytes):
    return lambda m: m.topic.matches(REPLIES) and m.properties.CorrelationData == corr


async def _all_heard(c) -> None:
    """Subscribe to the answers and the flights; return once the service has heard the three vehicles."""
    await c.subscribe(REPLIES, qos=1)
    await c.subscribe(f"fm2gcs/{FLEET}/flights/#", qos=1)
    await c.subscribe(f"fm2gcs/{FLEET}/vehicles/+/status", qos=1)
    heard = set()
    while len(heard) < 3:
        m = await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/+/status") and m.payload == b"online", 30)
        heard.add(str(m.topic))


async def _fly_until(c, flight_id: str, corr: bytes, text: str) -> None:
    """Ask for a short flight, return once a progress line of it holds ``text``."""
    await _ask(c, {"id": flight_id, "action": "fly", "case": "case1", "goal": SHORT_GOAL}, corr, FLEET)
    await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/flights/{flight_id}/progress") and text in _json(m)["detail"],
                 120)


async def _result(port: int, flight_id: str, timeout_s: float = 180) -> dict:
    """The flight's retained result, read by a new client (as a dashboard started late would)."""
    async with _client(port, f"result-{flight_id}") as c:
        await c.subscribe(f"fm2gcs/{FLEET}/flights/{flight_id}/result", qos=1)
        return _json(await _until(c, lambda m: True, timeout_s))


def _assert_all_down(mavlink_port: int) -> None:
    for sysid in (1, 2, 3):  # the vehicles themselves say so, to another ground station on the port
        st = subprocess.run([sys.executable, "-m", "gcs.cli", "status", f"udpin://127.0.0.1:{mavlink_port}", "--sysid",
                             str(sysid), "--duration", "1.0"], capture_output=True, text=True, timeout=60)
        assert st.returncode == 0 and "disarmed" in st.stdout and "landed ON_GROUND" in st.stdout, st.stdout + st.stderr


async def _status_of(c, fleet: str, rid: str) -> dict:
    await _ask(c, {"id": rid, "action": "status"}, rid.encode(), fleet)
    return _json(await _until(c, _answers(rid.encode()), 10))


async def _other_fleet_keeps_clear(c) -> None:
    """A second ground station (fleet b, no vehicles of its own) sees this fleet's vehicles and the flight's
    trajectories, and delays a plan that would cross the formation at the same time."""
    await c.subscribe("fm2gcs/b/service/status", qos=1)
    await _until(c, lambda m: m.topic.matches("fm2gcs/b/service/status") and _json(m)["status"] == "online", 20)
    await c.subscribe(f"fm2gcs/{FLEET}/trajectories/f2-1", qos=1)
    leader = _json(await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/trajectories/f2-1"), 10))
    st = await _status_of(c, "b", "sb1")
    assert st["other_fleets"][FLEET] == [1, 2, 3], st
    assert {f"{FLEET}/f2-1", f"{FLEET}/f2-2", f"{FLEET}/f2-3"} <= set(st["other_trajectories"]), st
    # the leader's route from its start as the formation sets off: delayed until the formation has gone by
    await _ask(c, {"id": "pb", "action": "plan", "start": [30, 40, 25], "goal": SHORT_GOAL,
                   "start_at_unix_s": leader["t_unix_s"][0]}, b"pb", "b")
    got = _json(await _until(c, lambda m: _answers(b"pb")(m) and _json(m)["status"] != "accepted", 60))
    assert got["status"] == "result" and got["delay_s"] > 0 and "keep clear" in got["detail"], got


async def test_a_flight_flies_through_a_broker_outage_and_its_result_waits_for_the_broker(flying_fleet):
    broker, svc, _, runs = flying_fleet
    async with _client(broker.port, "pilot") as c:
        await _all_heard(c)
        await _fly_until(c, "f1", b"f1", "10 % of the flight")
        await _ask(c, {"id": "g1", "action": "replan", "flight": "f1", "goal": NEW_GOAL}, b"g1", FLEET)
        assert _json(await _until(c, _answers(b"g1"), 10))["status"] == "result"
    broker.stop()  # mid-flight (the vehicles spread out to their starts)
    await asyncio.sleep(4.0)
    assert svc.poll() is None
    broker.start()  # a new broker, nothing retained: the result comes from the service's queue
    res = await _result(broker.port, "f1")
    assert res["status"] == "result" and res["summary"]["aborted"] is None, res["detail"]
    assert res["summary"]["end_states"] == ["landed and disarmed"] * 3
    assert any(f"new goal {tuple(NEW_GOAL)}" in line for line in res["lines"]), res["lines"]  # replanned in flight
    folder = runs / res["run_folder"].rsplit("/", 1)[1]
    assert (folder / "flight.tlog").stat().st_size > 100_000 and (folder / "summary.json").exists()
    log = (folder / "run.log").read_text()  # the outage, in the flight's log, while it flew
    assert log.index("10 % of the flight") < log.index("again in") < log.index("(connection 2,") < log.index("landing at")


async def test_a_flight_across_another_fleets_trajectory_is_refused_or_waits_before_anything_is_armed(flying_fleet):
    """Another fleet's vehicle parked, for ten minutes, where this formation's leader would begin: the fly
    request is refused before take-off, the answer saying whose trajectory, where and when; nothing armed.
    Parked for a few seconds only: the flight waits until it has gone, then flies."""
    broker = flying_fleet[0]
    plan = plan_case("case1", tuple(SHORT_GOAL))
    start = EnuFrame(DEFAULT_ORIGIN).to_geodetic(plan.trajectories[0].position_enu_m[:1])[0]
    now = time.time()
    parked = {"fleet": "other", "id": "parked", "t_unix_s": [now, now + 600.0], "lla": [list(start)] * 2}
    async with _client(broker.port, "pilot") as c:
        await _all_heard(c)
        await c.publish("fm2gcs/other/trajectories/parked", json.dumps(parked), qos=1, retain=True)
        async with asyncio.timeout(10):
            while "other/parked" not in (await _status_of(c, FLEET, f"s{time.monotonic_ns()}"))["other_trajectories"]:
                await asyncio.sleep(0.2)
        await _ask(c, {"id": "fx", "action": "fly", "case": "case1", "goal": SHORT_GOAL}, b"fx", FLEET)
        got = _json(await _until(c, lambda m: _answers(b"fx")(m) and _json(m)["status"] != "accepted"
                                 and _json(m)["status"] != "progress", 120))
        assert got["status"] == "error", got
        assert "would come within" in got["detail"] and "fleet other's trajectory parked" in got["detail"], got
        assert "nothing was armed" in got["detail"], got
        await c.subscribe(f"fm2gcs/{FLEET}/vehicles/+/state", qos=0)  # the vehicles' own word, after the answer
        states = {}
        while len(states) < 3:
            m = await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/+/state"), 10)
            states[str(m.topic)] = _json(m)
        assert not any(st["armed"] for st in states.values()), states
        await c.unsubscribe(f"fm2gcs/{FLEET}/vehicles/+/state")
        # parked only for the next 12 s: the flight waits until it has gone (10 s steps), then flies
        await c.publish("fm2gcs/other/trajectories/parked", b"", qos=1, retain=True)
        now = time.time()
        passing = {**parked, "id": "passing", "t_unix_s": [now, now + 12.0]}
        await c.publish("fm2gcs/other/trajectories/passing", json.dumps(passing), qos=1, retain=True)
        async with asyncio.timeout(10):
            while (await _status_of(c, FLEET, f"s{time.monotonic_ns()}"))["other_trajectories"] != ["other/passing"]:
                await asyncio.sleep(0.2)
        await _ask(c, {"id": "fy", "action": "fly", "case": "case1", "goal": SHORT_GOAL}, b"fy", FLEET)
        got = _json(await _until(c, lambda m: _answers(b"fy")(m) and "waiting" in _json(m)["detail"], 120))
        wait_s = float(got["detail"].split("waiting ")[1].split(" s before take-off to keep clear")[0])
        # in 10 s steps, as long as the rest of the passing trajectory (how much is left depends on how long
        # the formation took to plan: 20 s on a quiet machine, 10 s beside stress-ng)
        assert wait_s in (10.0, 20.0) and time.time() + wait_s >= now + 12.0 - 0.5, (got, time.time() - now)
        res = await _result(broker.port, "fy", 240)
        assert res["status"] == "result" and res["summary"]["all_landed_disarmed"], res["detail"]
        await c.publish("fm2gcs/other/trajectories/passing", b"", qos=1, retain=True)


async def test_abort_and_sigterm_end_flights_with_every_vehicle_down(flying_fleet):
    broker, svc, port, _ = flying_fleet
    other = serve_process(broker.port, free_udp_port(), "b")  # a second ground station, no vehicles of its own
    try:
        await _abort_and_sigterm(broker, svc, port)
    finally:
        other.terminate()
        other.wait(timeout=30)


async def _abort_and_sigterm(broker, svc, port) -> None:
    async with _client(broker.port, "pilot") as c:
        await _all_heard(c)
        # a mission upload to a vehicle on the ground: verified by the service's download
        await c.subscribe(f"fm2gcs/{FLEET}/vehicles/1/state", qos=0)
        state = _json(await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/1/state") and
                                   _json(m)["lat_deg"], 10))
        wp = {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True, "doJumpId": 1,
              "params": [0, 0, 0, None, state["lat_deg"] + 1e-4, state["lon_deg"], 20]}
        plan = {"fileType": "Plan", "version": 1, "groundStation": "test",
                "mission": {"version": 2, "items": [wp], "plannedHomePosition": [state["lat_deg"], state["lon_deg"], 0]},
                "geoFence": {"version": 2, "polygons": [], "circles": []}, "rallyPoints": {"version": 2, "points": []}}
        await _ask(c, {"id": "g0", "action": "replan", "goal": NEW_GOAL}, b"g0", FLEET)
        got = _json(await _until(c, _answers(b"g0"), 10))
        assert got["status"] == "error" and "no flight in the air" in got["detail"], got
        await _ask(c, {"id": "u1", "action": "upload", "vehicle": 1, "plan": plan}, b"u1", FLEET)
        a = [_json(await _until(c, _answers(b"u1"), 30)) for _ in range(2)]
        assert a[1]["status"] == "result" and "mission: 1 items uploaded and verified" in a[1]["detail"], a
        # an abort request: every vehicle holds, then lands; the flight's answer says so
        await _fly_until(c, "f2", b"f2", "% of the flight")
        await _other_fleet_keeps_clear(c)
        for req, why in (({"id": "f9", "action": "fly", "goal": SHORT_GOAL}, "flight f2 is in progress"),
                         ({"id": "u2", "action": "upload", "vehicle": 2, "plan": plan}, "is flying flight f2"),
                         ({"id": "a0", "action": "abort", "flight": "f7"}, "is f2, not f7")):
            await _ask(c, req, req["id"].encode(), FLEET)
            got = _json(await _until(c, _answers(req["id"].encode()), 10))
            assert got["status"] == "error" and why in got["detail"], got
        await _ask(c, {"id": "a1", "action": "abort", "flight": "f2"}, b"a1", FLEET)
        got = [_json(await _until(c, _answers(b"a1"), 120))["status"] for _ in range(2)]
        assert got == ["accepted", "result"]
        res = await _result(broker.port, "f2", 10)
        assert res["status"] == "error" and res["summary"]["aborted"] == "cancelled (abort request a1)", res
        assert res["summary"]["all_landed_disarmed"], res["summary"]["end_states"]
        st = await _status_of(c, "b", "sb2")  # the flight is over: its trajectories are gone from the broker
        assert not [t for t in st["other_trajectories"] if t.startswith(f"{FLEET}/f2-")], st["other_trajectories"]
        # SIGTERM mid-flight: the flight's safe end, then offline and exit 0
        await _fly_until(c, "f3", b"f3", "spreading out to the starts")
    assert svc.stop(120) == 0, svc.tail()
    res = await _result(broker.port, "f3", 10)
    assert res["summary"]["aborted"] == "cancelled (service stopped)" and res["summary"]["all_landed_disarmed"], res
    async with _client(broker.port, "late") as c:
        await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
        assert _json(await _until(c, lambda m: True, 5))["status"] == "offline"
    _assert_all_down(port)


async def test_an_abort_while_aborting_then_sigterm_leave_the_safe_end_to_bring_every_vehicle_down(flying_fleet):
    """A second abort, a fly request for the same vehicles, then SIGTERM, all during the safe end: none cuts it
    short or frees a vehicle; the result says how each vehicle ended, as the vehicles themselves do."""
    broker, svc, port, _ = flying_fleet
    async with _client(broker.port, "pilot") as c:
        await _all_heard(c)
        await _fly_until(c, "f4", b"f4", "% of the flight")
        await _ask(c, {"id": "a1", "action": "abort", "flight": "f4"}, b"a1", FLEET)
        assert _json(await _until(c, _answers(b"a1"), 10))["status"] == "accepted"
        await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/flights/f4/progress") and "ABORT" in _json(m)["detail"], 20)
        await _ask(c, {"id": "a2", "action": "abort", "flight": "f4"}, b"a2", FLEET)
        got = _json(await _until(c, _answers(b"a2"), 10))
        assert got["status"] == "accepted" and "still bringing the vehicles down" in got["detail"], got
        await _ask(c, {"id": "f5", "action": "fly", "case": "case1", "goal": SHORT_GOAL}, b"f5", FLEET)
        got = _json(await _until(c, _answers(b"f5"), 10))
        assert got["status"] == "error" and "flight f4 is in progress" in got["detail"], got
    svc.send_signal(15)  # SIGTERM while it comes down
    assert svc.finish(180) == 0, svc.tail()
    assert "still bringing the vehicles down" in svc.stdout_text + svc.stderr_text
    res = await _result(broker.port, "f4", 10)
    assert res["summary"]["aborted"] == "cancelled (abort request a1)", res["summary"]
    assert res["summary"]["end_states"] == ["landed and disarmed"] * 3, res["summary"]
    _assert_all_down(port)


async def test_sigterm_during_a_broker_outage_ends_the_flight_safely(flying_fleet):
    broker, svc, port, runs = flying_fleet
    async with _client(broker.port, "pilot") as c:
        await _all_heard(c)
        await _fly_until(c, "f6", b"f6", "spreading out to the starts")
    broker.stop()
    await asyncio.sleep(2.0)
    assert svc.stop(180) == 0, svc.tail()
    summary = json.loads(next(runs.glob("*-f6/summary.json")).read_text())
    assert summary["aborted"] == "cancelled (service stopped)" and summary["all_landed_disarmed"], summary
    _assert_all_down(port)
    broker.start()


#: Values no field of any request takes: wildcards and levels for ids and topics, wrong types, huge numbers.
HOSTILE = ["x#", "+", "$SYS/x", "a/b", "a\u0000b", "é" * 100, -1, 2 ** 70, 1e308, True, [], {}, [1, 2],
           {"a": [[[[]]]]}, "1"]
#: One request of each action, each refused by the service as it is (an unknown vehicle, a flight that is not
#: the one flying, a goal inside the terrain), so that no mutation of one field can act on the flight.
BASES = [{"action": "status"}, {"action": "hold", "vehicle": 200}, {"action": "land", "vehicle": 200},
         {"action": "return", "vehicle": 200}, {"action": "plan", "start": [30, 40, 25], "goal": [30, 40, 0]},
         {"action": "fly", "goal": [48, 40, 26]}, {"action": "replan", "flight": "zz", "goal": [58, 30, 28]},
         {"action": "abort", "flight": "zz"}, {"action": "upload", "vehicle": 200, "plan": {}}]
FIELDS = {"status": [], "hold": ["vehicle"], "land": ["vehicle"], "return": ["vehicle"],
          "plan": ["scenario", "start", "goal", "flight_level", "alpha", "start_at_unix_s"],
          "fly": ["case", "followers", "start", "goal", "goal_geo", "vehicles", "abort_action", "on_lost"],
          "replan": ["flight", "zone", "goal"], "abort": ["flight"], "upload": ["vehicle", "plan"]}
#: Replans of the flight in progress that are refused, as fm2gcs fly --events refuses them in a file.
async def test_a_flight_to_a_place_flies_over_flat_ground_and_the_map_shows_the_fence_uploaded_before(flying_fleet):
    """A fence circle uploaded to vehicle 2 by a request, then ``fly`` with ``goal_geo`` (150 m north of the
    leader's home, 25 m up; the service has no --dem: flat ground at the leader's home, as PX4 SITL's): the
    formation (a block of three, 45 m apart, the map 900 m by 1200 m) flies there and lands, and the flight's
    retained map carries the fence, named for vehicle 2."""
    broker, svc, port, _ = flying_fleet
    async with _client(broker.port, "pilot") as c:
        await _all_heard(c)
        await c.subscribe(f"fm2gcs/{FLEET}/vehicles/1/state", qos=0)
        state = _json(await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/1/state") and
                                   _json(m)["lat_deg"], 10))
        lat, lon = state["lat_deg"], state["lon_deg"]
        fence = {"version": 2, "polygons": [], "circles": [{"version": 1, "inclusion": True,
                                                             "circle": {"center": [lat, lon], "radius": 900}}]}
        plan = {"fileType": "Plan", "version": 1, "groundStation": "test",
                "mission": {"version": 2, "items": [], "plannedHomePosition": [lat, lon, 0]},
                "geoFence": fence, "rallyPoints": {"version": 2, "points": []}}
        await _ask(c, {"id": "u5", "action": "upload", "vehicle": 2, "plan": plan}, b"u5", FLEET)
        a = [_json(await _until(c, _answers(b"u5"), 30)) for _ in range(2)]
        assert a[1]["status"] == "result" and "fence: 1 items uploaded and verified" in a[1]["detail"], a
        await c.subscribe(f"fm2gcs/{FLEET}/map", qos=1)
        # the shape and the map's extent asked for, as fly --shape and --size-m (a hundred's flight asks the same)
        await _ask(c, {"id": "p5", "action": "fly", "goal_geo": [lat + 150 / 111_180, lon, 25], "shape": "block:2,45",
                       "size_m": [900, 1200]}, b"p5", FLEET)
        accepted = _json(await _until(c, _answers(b"p5"), 10))
        assert "over flat ground at the leader's home" in accepted["detail"], accepted
        seen = _json(await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/map"), 120))
        assert seen["flight"] == "p5", seen
        (zone,) = seen["zones"]
        assert zone["kind"] == "inclusion" and zone["name"] == "vehicle 2's fence: fence circle 0", zone
    res = await _result(broker.port, "p5", 240)
    assert res["status"] == "result" and res["summary"]["aborted"] is None, res["detail"]
    assert res["summary"]["end_states"] == ["landed and disarmed"] * 3
    assert res["summary"]["min_separation_m"] > 30.0, res["summary"]


BAD_REPLANS = [({"goal": [999, 999, 999]}, "outside the grid"), ({"goal": [48, 40, 0]}, "inside terrain"),
               ({"goal": [1, 2]}, "goal"), ({"zone": {"type": "Nope"}}, "not GeoJSON"),
               ({"zone": {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates":
                 [[[8.52, 47.38], [8.53, 47.39], [8.53, 47.38], [8.52, 47.39], [8.52, 47.38]]]}}}, ""),
               ({"goal": [58, 30, 28], "zone": {"type": "Nope"}}, ""), ({}, "")]


async def test_hostile_requests_mid_flight_are_refused_and_the_formation_flies_on(flying_fleet):
    """Every field of every request given a hostile value, and replans that cannot be flown, while a formation
    flies: each is answered with an error, none acts on the flight, the service stays up and the flight lands."""
    broker, svc, port, _ = flying_fleet
    requests = []
    for base in BASES:
        requests.append({"id": f"b-{base['action']}", **base})
        for name in ["id", "reply_to", "action"] + FIELDS[base["action"]]:
            requests += [{"id": f"h{len(requests)}", **base, name: v} for v in HOSTILE]
    requests += [{"id": f"r{k}", "action": "replan", "flight": "f8", **fields} for k, (fields, _) in enumerate(BAD_REPLANS)]
    async with _client(broker.port, "hostile") as c:
        await _all_heard(c)
        await _fly_until(c, "f8", b"f8", "% of the flight")
        await c.subscribe(f"fm2gcs/{FLEET}/responses", qos=1)
        for k, req in enumerate(requests):
            await _ask(c, json.dumps(req).encode(), f"q{k}".encode(), FLEET)
        answered: dict[bytes, dict] = {}
        async with asyncio.timeout(120):
            while len(answered) < len(requests):
                m = await c.messages.__anext__()
                corr = getattr(m.properties, "CorrelationData", None) if m.properties else None
                if corr and corr.startswith(b"q") and (m.topic.matches(REPLIES) or m.topic.matches(f"fm2gcs/{FLEET}/responses")) \
                        and _json(m)["status"] != "accepted":
                    answered.setdefault(corr, _json(m))
        # only a status (it reads, it acts on nothing) may be answered with a result
        wrong = [(requests[int(k[1:])], a) for k, a in answered.items()
                 if a["status"] != "error" and requests[int(k[1:])].get("action") != "status"]
        assert not wrong, wrong[:5]
        for k, (fields, why) in enumerate(BAD_REPLANS):
            a = answered[f"q{len(requests) - len(BAD_REPLANS) + k}".encode()]
            assert why in a["detail"], (fields, a)
        assert svc.poll() is None
    res = await _result(broker.port, "f8", 240)
    assert res["status"] == "result" and res["summary"]["aborted"] is None, res["detail"]
    assert res["summary"]["end_states"] == ["landed and disarmed"] * 3
    assert svc.stop(60) == 0, svc.tail()
    _assert_all_down(port)
