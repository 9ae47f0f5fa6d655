"""Planning workers on a shared subscription: the broker spreads plan jobs over two ``fm2gcs worker``
processes; a worker killed mid-plan loses no request (the service sends the job again), and no result is
taken twice."""

import asyncio
import os
import signal
import json

from tests.gcs.service.conftest import free_udp_port, serve_process, worker_process
from tests.gcs.service.test_serve import REPLIES, _ask, _client, _json, _until
from tests.processes import stop_all

FLEET = "workers"
X2 = {"action": "plan", "scenario": "paper-x2", "start": [60, 80, 50], "goal": [224, 80, 60]}


async def _wait_ready(c, topic_filter: str) -> None:
    await c.subscribe(topic_filter, qos=1)
    await _until(c, lambda m: _json(m)["status"] == "online", 20)


async def _answers(c, ids: set[str], timeout_s: float) -> dict:
    done = {}
    while len(done) < len(ids):
        m = await _until(c, lambda m: m.topic.matches(REPLIES) and _json(m)["status"] != "accepted", timeout_s)
        done[_json(m)["id"]] = _json(m)
    return done


async def test_two_workers_share_the_jobs(broker):
    svc = serve_process(broker.port, free_udp_port(), FLEET, "--plan-processes", "0")
    workers = [worker_process(broker.port, FLEET, f"w{k}") for k in (1, 2)]
    try:
        async with _client(broker.port, "client") as c:
            await c.subscribe(REPLIES, qos=1)
            await _wait_ready(c, f"fm2gcs/{FLEET}/service/status")
            await asyncio.sleep(3.0)  # the workers' subscriptions in place
            ids = {f"j{k}" for k in range(6)}
            for rid in sorted(ids):
                await _ask(c, {"id": rid, **X2}, rid.encode(), FLEET)
            done = await _answers(c, ids, 120)
        assert all(a["status"] == "result" for a in done.values()), done
        by = {a["plan"]["worker"] for a in done.values()}
        assert by == {"w1", "w2"}  # the broker gave each worker some of them
        lengths = {round(a["plan"]["length_m"]) for a in done.values()}
        assert len(lengths) == 1  # the same plan, wherever it was made
    finally:
        stop_all(svc, *workers)


async def test_a_worker_killed_mid_plan_loses_no_request(broker):
    svc = serve_process(broker.port, free_udp_port(), FLEET, "--plan-processes", "0", "--plan-retry-s", "4")
    first = worker_process(broker.port, FLEET, "doomed")
    second = None
    try:
        async with _client(broker.port, "client") as c:
            await c.subscribe(REPLIES, qos=1)
            await c.subscribe(f"fm2gcs/{FLEET}/plan-jobs", qos=1)
            await _wait_ready(c, f"fm2gcs/{FLEET}/service/status")
            await asyncio.sleep(3.0)
            await _ask(c, {"id": "k1", **X2}, b"k1", FLEET)
            await _until(c, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/plan-jobs"), 20)  # the job is out
            await asyncio.sleep(0.3)  # ... and the doomed worker planning it
            os.killpg(first.pid, signal.SIGKILL)  # the worker and its planning process, mid-plan
            first.wait(timeout=10)
            second = worker_process(broker.port, FLEET, "survivor")
            done = await _answers(c, {"k1"}, 120)
        assert done["k1"]["status"] == "result" and done["k1"]["plan"]["worker"] == "survivor"
    finally:
        stop_all(*[p for p in (svc, first, second) if p is not None])
    # the service says how often it sent the job again, in its goodbye
    async with _client(broker.port, "late") as c:
        await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
        m = await _until(c, lambda m: True, 5)
        assert _json(m)["counters"]["plan_jobs_sent_again"] >= 1
        assert json.loads(m.payload)["status"] == "offline"


def test_sigterm_ends_a_worker_whose_broker_has_stopped_answering(broker):
    """A broker frozen with the worker's connection open (as one behind a network partition): SIGTERM still
    ends the worker, exit 0, in bounded time."""
    worker = worker_process(broker.port, FLEET, "w1")
    try:
        worker.wait_for_line("taking plan jobs", 60)
        broker.proc.send_signal(signal.SIGSTOP)
        try:
            assert worker.stop(30) == 0, worker.tail()
        finally:
            broker.proc.send_signal(signal.SIGCONT)
    finally:
        worker.stop(10, signal.SIGKILL)
