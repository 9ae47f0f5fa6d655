"""``fm2gcs bench fuzz``'s bus part: ``fm2gcs serve`` with simulated vehicles and a mosquitto started for the
run, given hostile requests (every action, each with a field set to a hostile value: topic wildcards, NaN,
huge numbers, wrong types, duplicate keys, reply topics it may not write, oversized bodies, bytes that
are not JSON) and foreign messages (other fleets' trajectories, valid and not, their vehicles' statuses).
Printed: the service's memory and its answer time to a status request before and after, whether it is
still up and listing its vehicles, and its counters.

No hostile request may act: a plan or fly request always has a hostile id as well (it would plan or fly
if it were valid), so what the service does with the rest is only answering."""

from __future__ import annotations

import asyncio
import json
import random
import sys
import time
from pathlib import Path

import numpy as np

from gcs.cli.bench_workers import bench_broker, service_and_sim

FLEET = "fuzz"
VEHICLES = 2
REPLIES = f"fm2gcs/{FLEET}/replies/bench"
#: Status requests timed before and after (the answer time's median and worst are printed).
PROBES = 20

HOSTILE_STRINGS = ["p#1", "x+", "#", "+", "$SYS/x", "a\x00b", "/", "a//b", "", " ", "x" * 300, "é" * 40, "..", "\ud800"]
HOSTILE_NUMBERS = [float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 1e-320, 2 ** 64, -2 ** 63, 0, -1, 256, 1e9]
HOSTILE_OTHERS = [None, True, False, [], {}, [1, 2], {"a": 1}, "1", "nan", [[0, 0, 0]] * 3]
FIELDS = {
    "status": {},
    "hold": {"vehicle": 1}, "land": {"vehicle": 1}, "return": {"vehicle": 1},
    "plan": {"scenario": "paper", "start": [30, 40, 25], "goal": [112, 40, 30], "start_at_unix_s": 2e9},
    "fly": {"followers": 2, "shape": "triangle", "goal": [48, 40, 26], "abort_action": "land"},
    "replan": {"goal": [60, 40, 26], "zone": {"type": "Polygon", "coordinates": [[[8.5, 47.3], [8.6, 47.3], [8.6, 47.4]]]}},
    "abort": {"flight": "f1"},
    "upload": {"vehicle": 1, "plan": {"fileType": "Plan"}},
}


def _hostile(rng: random.Random):
    return rng.choice([rng.choice(HOSTILE_STRINGS), rng.choice(HOSTILE_NUMBERS), rng.choice(HOSTILE_OTHERS)])


def _request(rng: random.Random, k: int) -> bytes:
    """One hostile request body."""
    kind = rng.random()
    if kind < 0.05:
        return bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 200)))  # not JSON, maybe not UTF-8
    if kind < 0.08:
        return b'{"id": "a", "action": "status", "action": "fly"}'  # duplicate keys
    if kind < 0.09:
        return b'{"id": "big", "action": "status", "pad": "' + b"x" * 70_000 + b'"}'  # over max_request_bytes
    action = rng.choice(list(FIELDS))
    req = {"id": f"r{k}", "action": action, **FIELDS[action]}
    field = rng.choice(list(req) + ["reply_to", "extra"])
    req[field] = _hostile(rng)
    if field == "reply_to" and rng.random() < 0.5:
        req["reply_to"] = rng.choice([f"fm2gcs/{FLEET}/service/status", f"fm2gcs/{FLEET}/requests",
                                      "fm2gcs/other/requests", f"fm2gcs/{FLEET}/vehicles/1/status"])
    if action in ("plan", "fly"):
        req["id"] = rng.choice(["p#1", "x+", "#", ""])  # never a valid plan or flight
    try:
        return json.dumps(req, allow_nan=True).encode("utf-8", "surrogatepass")
    except (TypeError, ValueError):
        return b"{}"


def _foreign(rng: random.Random, k: int) -> tuple[str, bytes]:
    """One message of another fleet: a trajectory (valid, over already, huge, or broken) or a vehicle status."""
    fleet = f"f{k % 50}"
    kind = rng.random()
    if kind < 0.3:
        return f"fm2gcs/{fleet}/vehicles/{rng.randint(1, 255)}/status", rng.choice([b"online", b"lost", b"x" * 100])
    n = rng.choice([2, 100, 2000, 20_000]) if kind < 0.9 else 5
    start = time.time() + rng.uniform(-3600, 3600)
    t = [start + i for i in range(n)]
    lla = [[47.38 + i * 1e-6, 8.52, 500.0] for i in range(n)]
    if kind >= 0.9:
        lla[0][0] = rng.choice(HOSTILE_NUMBERS)
    body = {"fleet": fleet, "id": f"t{k}", "t_unix_s": t, "lla": lla}
    return f"fm2gcs/{fleet}/trajectories/t{k}", json.dumps(body, allow_nan=True).encode()


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


async def _status_ms(c, tag: str) -> tuple[list[float], dict]:
    """Answer times of PROBES status requests, one after another, in ms, and the last answer."""
    from paho.mqtt.packettypes import PacketTypes
    from paho.mqtt.properties import Properties

    out = []
    for k in range(PROBES):
        props = Properties(PacketTypes.PUBLISH)
        props.ResponseTopic, props.CorrelationData = REPLIES, f"{tag}{k}".encode()
        t0 = time.perf_counter()
        await c.publish(f"fm2gcs/{FLEET}/requests", json.dumps({"id": f"{tag}{k}", "action": "status"}), qos=1,
                        properties=props)
        async with asyncio.timeout(30):
            async for m in c.messages:
                if m.topic.matches(REPLIES) and m.properties.CorrelationData == f"{tag}{k}".encode():
                    body = json.loads(m.payload)
                    break
        out.append((time.perf_counter() - t0) * 1000)
    return out, body


async def _run(port: int, messages: int, seed: int, pid: int, quiet: bool) -> dict:
    import aiomqtt

    rng = random.Random(seed)
    from gcs.service.bus import NO_DELAY

    async with aiomqtt.Client("127.0.0.1", port, protocol=aiomqtt.ProtocolVersion.V5, identifier="bench-fuzz",
                              socket_options=NO_DELAY) as c:
        await c.subscribe(REPLIES, qos=1)
        await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
        async with asyncio.timeout(60):  # the service online, its vehicles listed
            async for m in c.messages:
                if m.topic.matches(f"fm2gcs/{FLEET}/service/status") and json.loads(m.payload)["status"] == "online":
                    break
            while True:
                _, body = await _status_ms(c, "w")
                if len(body.get("vehicles", [])) == VEHICLES:
                    break
                await asyncio.sleep(0.5)
        rss0 = _rss_mb(pid)
        before, _ = await _status_ms(c, "b")
        t0 = time.monotonic()
        for k in range(messages):
            if rng.random() < 0.8:
                await c.publish(f"fm2gcs/{FLEET}/requests", _request(rng, k), qos=0)
            else:
                topic, payload = _foreign(rng, k)
                await c.publish(topic, payload, qos=0, retain=rng.random() < 0.5)
            if k % 200 == 0:
                await asyncio.sleep(0.01)  # the broker's queue to the service is bounded: pace the flood
            if not quiet and sys.stderr.isatty() and k % 5000 == 0:
                print(f"\r  {k}/{messages} messages", end="", file=sys.stderr, flush=True)
        sent_s = time.monotonic() - t0
        after, body = await _status_ms(c, "a")  # answered behind everything queued before it
        rss1 = _rss_mb(pid)
    return {"messages": messages, "seed": seed, "sent_s": round(sent_s, 1),
            "rss_before_mb": round(rss0, 1), "rss_after_mb": round(rss1, 1),
            "status_ms_before_p50": round(float(np.median(before)), 1), "status_ms_before_max": round(max(before), 1),
            "status_ms_after_p50": round(float(np.median(after)), 1), "status_ms_after_max": round(max(after), 1),
            "vehicles_listed_after": [v["sysid"] for v in body["vehicles"]],
            "other_trajectories_kept": len(body["other_trajectories"]), "counters": body["counters"]}


def bench_bus_fuzz(messages: int, seed: int, quiet: bool) -> dict:
    """The bus part of ``bench fuzz`` (see the module docstring)."""
    with bench_broker() as port, service_and_sim(port, FLEET, VEHICLES) as svc:
        out = asyncio.run(_run(port, messages, seed, svc.pid, quiet))
        out["service_up_after"] = svc.poll() is None
    return out
