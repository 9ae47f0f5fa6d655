"""``fm2gcs serve`` as a user runs it, with a real mosquitto and simulated vehicles in their own
processes, watched and asked by an independent aiomqtt client (MQTT 5)."""

import asyncio
import json
import signal
import subprocess

import aiomqtt
import pytest
from paho.mqtt.packettypes import PacketTypes
from paho.mqtt.properties import Properties

from tests.gcs.conftest import sim_process
from tests.gcs.service.conftest import free_udp_port, serve_process
from tests.processes import stop_all

FLEET = "test"


@pytest.fixture
def fleet(broker):
    """(broker, serve process) with two simulated vehicles sending to the service."""
    port = free_udp_port()
    sim = sim_process("--vehicles", "2", "--speed", "4", "--preflight-s", "0.5", "--gcs-port-base", "0",
                      "--gcs-remote", str(port), "--no-api-link")
    svc = serve_process(broker.port, port, FLEET)
    yield broker, svc
    stop_all(svc, sim)


async def _until(client, predicate, timeout_s: float = 15.0):
    """The first message ``predicate(message)`` accepts, within ``timeout_s``."""
    async def look():
        async for m in client.messages:
            if predicate(m):
                return m
    return await asyncio.wait_for(look(), timeout_s)

#: Where the tests' clients ask to be answered: under each fleet's replies tree.
REPLIES = "fm2gcs/+/replies/client"


def _client(port: int, name: str) -> aiomqtt.Client:
    return aiomqtt.Client("127.0.0.1", port, identifier=name, protocol=aiomqtt.ProtocolVersion.V5, timeout=5)


def _json(m) -> dict:
    return json.loads(m.payload)


async def _ask(client, request: dict | bytes, corr: bytes, fleet: str = FLEET):
    props = Properties(PacketTypes.PUBLISH)
    props.ResponseTopic = f"fm2gcs/{fleet}/replies/client"
    props.CorrelationData = corr
    payload = request if isinstance(request, bytes) else json.dumps(request).encode()
    await client.publish(f"fm2gcs/{fleet}/requests", payload, qos=1, properties=props)


async def test_the_service_publishes_the_fleet_and_answers_requests(fleet):
    broker, svc = fleet
    async with _client(broker.port, "watcher") as c:
        await c.subscribe(f"fm2gcs/{FLEET}/#", qos=1)
        await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/service/status") and _json(m)["status"] == "online")
        states = {}
        while len(states) < 2:
            m = await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/+/state") and _json(m)["lat_deg"])
            states[_json(m)["sysid"]] = _json(m)
        assert sorted(states) == [1, 2] and all(s["armed"] is False and s["connected"] for s in states.values())
        # malformed, too large, unknown vehicle: an error answer each, with the request's correlation data
        for k, (req, why) in enumerate([(b"{nope", "request is not JSON"),
                                        ({"id": "r1", "action": "land"}, "vehicle: Field required"),
                                        ({"id": "r2", "action": "fly-to-the-moon", "vehicle": 1}, "action"),
                                        (b"x" * 70000, "larger than 65536"),
                                        ({"id": "r3", "action": "land", "vehicle": 9}, "no vehicle 9")]):
            corr = f"c{k}".encode()
            await _ask(c, req, corr)
            a = await _until(c, lambda m: m.topic.matches(REPLIES) and m.properties.CorrelationData == corr)
            assert _json(a)["status"] == "error" and why in _json(a)["detail"], _json(a)
        # a good one: accepted, then the result; the vehicle really is in HOLD
        await _ask(c, {"id": "h1", "action": "hold", "vehicle": 2}, b"h")
        got = []
        while len(got) < 2:
            a = await _until(c, lambda m: m.topic.matches(REPLIES) and m.properties.CorrelationData == b"h")
            got.append(_json(a)["status"])
        assert got == ["accepted", "result"]
        m = await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/2/state") and _json(m)["mode"] == "HOLD")
        assert m is not None
        # a 3.1.1-style client: the reply topic in the payload
        await c.publish(f"fm2gcs/{FLEET}/requests", json.dumps({"id": "s1", "action": "status",
                                                                "reply_to": f"fm2gcs/{FLEET}/replies/client"}), qos=1)
        a = await _until(c, lambda m: m.topic.matches(REPLIES) and _json(m)["id"] == "s1")
        assert [v["sysid"] for v in _json(a)["vehicles"]] == [1, 2]
    async with _client(broker.port, "late-online") as c:  # a late subscriber learns the status: retained
        await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
        m = await _until(c, lambda m: True, 5)
        assert m.retain and _json(m)["status"] == "online"
    # SIGTERM: offline (retained), exit 0
    svc.send_signal(signal.SIGTERM)
    assert svc.wait(timeout=15) == 0
    async with _client(broker.port, "late") as c:
        await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
        m = await _until(c, lambda m: True, 5)
        assert _json(m)["status"] == "offline" and _json(m)["counters"]["requests_refused"] == 5


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` now (Linux: each thread's ``children`` in /proc)."""
    from pathlib import Path

    found, todo = set(), [pid]
    while todo:
        for children in Path(f"/proc/{todo.pop()}/task").glob("*/children"):
            try:
                kids = {int(k) for k in children.read_text().split()}
            except OSError:  # gone meanwhile
                continue
            todo += list(kids - found)
            found |= kids
    return found


def _alive(pid: int) -> bool:
    from pathlib import Path

    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


async def test_a_killed_service_is_announced_offline_by_its_last_will_and_leaves_no_process(broker):
    """SIGKILL (a machine's OOM killer, kill -9): the broker announces the service offline by its will, and its
    planning worker ends with it (it was left behind, idle for good, before it watched its parent)."""
    svc = serve_process(broker.port, free_udp_port(), FLEET)
    try:
        async with _client(broker.port, "watcher") as c:
            await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
            await _until(c, lambda m: _json(m)["status"] == "online")
            below = _descendants(svc.pid)
            assert below, "the service's planning worker is up once it is online"
            svc.kill()
            m = await _until(c, lambda m: _json(m)["status"] == "offline", 20)
            assert "counters" not in _json(m)  # the broker's will, not the service's own goodbye
        async with asyncio.timeout(15):
            while left := {p for p in below if _alive(p)}:
                await asyncio.sleep(0.2)
        assert not left
    finally:
        svc.kill()
        svc.wait(timeout=10)


async def test_sigterm_ends_the_service_when_the_broker_has_stopped_answering(broker):
    """A broker frozen with its connections open (as one behind a network partition): the service's goodbye
    and its disconnect are not answered, and still SIGTERM ends it, exit 0, in bounded time; the thawed
    broker then has the service offline."""
    svc = serve_process(broker.port, free_udp_port(), FLEET)
    try:
        async with _client(broker.port, "watcher") as c:
            await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
            await _until(c, lambda m: _json(m)["status"] == "online")
            broker.proc.send_signal(signal.SIGSTOP)
            try:
                assert svc.stop(30) == 0, svc.tail()
            finally:
                broker.proc.send_signal(signal.SIGCONT)
        assert "could not say offline" in svc.stdout_text, svc.tail()
        async with _client(broker.port, "late") as c:
            await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
            assert _json(await _until(c, lambda m: True, 10))["status"] == "offline"
    finally:
        svc.stop(10, signal.SIGKILL)


async def test_a_telemetry_only_service_refuses_commands(broker):
    port = free_udp_port()
    sim = sim_process("--vehicles", "1", "--gcs-port-base", "0", "--gcs-remote", str(port),
                      "--no-api-link")
    svc = serve_process(broker.port, port, FLEET, "--telemetry-only")
    try:
        async with _client(broker.port, "watcher") as c:
            await c.subscribe(REPLIES, qos=1)
            await c.subscribe(f"fm2gcs/{FLEET}/vehicles/1/state", qos=0)
            await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/1/state"))
            await _ask(c, {"id": "l1", "action": "land", "vehicle": 1}, b"l")
            a = await _until(c, lambda m: m.topic.matches(REPLIES))
            assert _json(a)["status"] == "error" and "does not take commands" in _json(a)["detail"]
    finally:
        for p in (svc, sim):
            p.terminate()
            p.wait(timeout=15)


async def test_a_broker_outage_is_ridden_out_and_the_retained_state_republished(fleet):
    broker, svc = fleet
    async with _client(broker.port, "watcher") as c:
        await c.subscribe(f"fm2gcs/{FLEET}/vehicles/1/status", qos=1)
        assert (await _until(c, lambda m: True)).payload == b"online"
    broker.stop()
    await asyncio.sleep(2.0)
    assert svc.poll() is None  # still running
    broker.start()  # a new broker, nothing retained: the service must say it all again
    async with _client(broker.port, "watcher2") as c:
        await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
        await c.subscribe(f"fm2gcs/{FLEET}/vehicles/+/status", qos=1)
        seen = set()
        while len(seen) < 3:
            m = await _until(c, lambda m: True, 30)
            seen.add(str(m.topic))
        assert seen == {f"fm2gcs/{FLEET}/service/status", f"fm2gcs/{FLEET}/vehicles/1/status",
                        f"fm2gcs/{FLEET}/vehicles/2/status"}


def test_bad_configuration_is_one_line_exit_2(tmp_path):
    import sys

    f = tmp_path / "bad.toml"
    f.write_text('fleet = "a/b"\n')
    run = subprocess.run([sys.executable, "-m", "gcs.cli.main", "serve", "--config", str(f)], capture_output=True,
                         text=True, timeout=30)
    assert run.returncode == 2 and "bad.toml: fleet: String should match pattern" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def _readme_client() -> str:
    from pathlib import Path

    text = (Path(__file__).resolve().parents[3] / "README.md").read_text()
    block = text.split("or from Python (aiomqtt):\n\n```python\n", 1)[1].split("```", 1)[0]
    return block.replace("print(asyncio.run(land(1)))\n", "")


async def test_the_readmes_python_client_lands_a_vehicle(fleet):
    broker, _ = fleet
    scope: dict = {}
    exec(compile(_readme_client(), "README.md", "exec"), scope)
    async with _client(broker.port, "watcher") as c:  # wait until the service hears vehicle 1
        await c.subscribe(f"fm2gcs/{FLEET}/vehicles/1/status", qos=1)
        await _until(c, lambda m: m.payload == b"online")
    answers = await asyncio.wait_for(scope["land"](1, fleet=FLEET, port=broker.port), 30)
    # on the ground PX4 (and so the simulator) denies NAV_LAND: the vehicle's own refusal reaches the client
    assert [a["status"] for a in answers] == ["accepted", "error"] and answers[0]["id"] == "land-1", answers
    assert "NAV_LAND refused: DENIED" in answers[1]["detail"]


async def test_a_plan_is_made_in_a_worker_process_while_the_states_keep_coming(fleet):
    import time

    broker, _ = fleet
    async with _client(broker.port, "planner-client") as c:
        await c.subscribe(REPLIES, qos=1)
        await c.subscribe(f"fm2gcs/{FLEET}/vehicles/1/state", qos=0)
        await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/1/state"))
        await _ask(c, {"id": "p1", "action": "plan", "scenario": "paper-x2", "start": [60, 80, 50],
                       "goal": [224, 80, 60]}, b"p")
        states, answers = [], []
        while not answers or answers[-1]["status"] == "accepted":
            m = await _until(c, lambda m: True, 120)
            if m.topic.matches(REPLIES):
                answers.append(_json(m))
            else:
                states.append(time.monotonic())
        assert [a["status"] for a in answers] == ["accepted", "result"], answers
        plan = answers[-1]["plan"]
        assert plan["cells"] == [240, 180, 80] and plan["points"] > 100 and plan["length_m"] > 1000
        gaps = [b - a for a, b in zip(states, states[1:])]
        assert len(states) >= 3 and max(gaps) < 1.0  # 5 Hz states on through the plan
        await _ask(c, {"id": "p2", "action": "plan", "start": [30, 40, 0], "goal": [112, 40, 30]}, b"q")
        a = await _until(c, lambda m: m.topic.matches(REPLIES) and _json(m)["status"] != "accepted", 60)
        assert _json(a)["status"] == "error" and "inside terrain" in _json(a)["detail"]


async def test_system_ids_named_by_a_packet_or_two_are_not_listed_as_the_fleet(broker):
    """253 system ids invented by one heartbeat each (and three by a heartbeat and one position) are not the
    fleet: the service lists, and takes commands for, only vehicles heard with positions for a while."""
    import socket

    from pymavlink.dialects.v20 import common as mavlink

    port = free_udp_port()
    sim = sim_process("--vehicles", "1", "--speed", "4", "--preflight-s", "0.5", "--gcs-port-base", "0",
                      "--gcs-remote", str(port), "--no-api-link")
    svc = serve_process(broker.port, port, FLEET)
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        async with _client(broker.port, "watcher") as c:
            await c.subscribe(f"fm2gcs/{FLEET}/#", qos=1)
            await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/service/status") and _json(m)["status"] == "online")
            for sid in range(3, 256):
                mav = mavlink.MAVLink(None, srcSystem=sid, srcComponent=1)
                peer.sendto(mav.heartbeat_encode(2, 12, 0, 0, 3).pack(mav), ("127.0.0.1", port))
                if sid < 6:
                    pos = mav.global_position_int_encode(1000, 473977420, 85455940, 488000, 0, 0, 0, 0, 0)
                    peer.sendto(pos.pack(mav), ("127.0.0.1", port))
            await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/1/state") and _json(m)["lat_deg"], 20)
            await asyncio.sleep(3.0)  # longer than a vehicle takes to be listed
            await _ask(c, {"id": "s", "action": "status"}, b"s")
            a = await _until(c, lambda m: m.topic.matches(REPLIES) and m.properties.CorrelationData == b"s")
            assert [v["sysid"] for v in _json(a)["vehicles"]] == [1]
            await _ask(c, {"id": "l4", "action": "land", "vehicle": 4}, b"l4")
            a = await _until(c, lambda m: m.topic.matches(REPLIES) and m.properties.CorrelationData == b"l4")
            assert _json(a)["status"] == "error" and "no vehicle 4 (heard [1])" in _json(a)["detail"]
    finally:
        peer.close()
        stop_all(svc, sim)
