"""Several ground stations on one broker: each sees the other's trajectories (and vehicles); a plan that
would come within the safe distance of another fleet's trajectory at the same time is delayed until it
keeps clear, or refused when no allowed delay does, the answer saying where and when."""

import asyncio
import json
import time

from tests.gcs.service.conftest import free_udp_port, serve_process
from tests.gcs.service.test_serve import REPLIES, _ask, _client, _json, _until
from tests.processes import stop_all

ROUTE = {"action": "plan", "scenario": "paper", "start": [30, 40, 25], "goal": [112, 40, 30]}


def _service(broker, tmp_path, fleet: str, max_delay_s: float):
    cfg = tmp_path / f"{fleet}.toml"
    cfg.write_text(f"safe_distance_m = 30.0\nmax_delay_s = {max_delay_s}\ncruise_mps = 5.0\n")
    return serve_process(broker.port, free_udp_port(), fleet, "--config", str(cfg))


async def _plan(c, fleet: str, rid: str, start_at: float) -> dict:
    await _ask(c, {"id": rid, **ROUTE, "start_at_unix_s": start_at}, rid.encode(), fleet)
    m = await _until(c, lambda m: m.topic.matches(REPLIES) and m.properties.CorrelationData == rid.encode()
                     and _json(m)["status"] != "accepted", 60)
    return _json(m)


async def test_a_second_fleet_keeps_clear_of_the_first(broker, tmp_path):
    services = [_service(broker, tmp_path, "a", 0), _service(broker, tmp_path, "b", 60), _service(broker, tmp_path, "c", 0)]
    try:
        async with _client(broker.port, "client") as c:
            await c.subscribe(REPLIES, qos=1)
            for f in ("a", "b", "c"):
                await c.subscribe(f"fm2gcs/{f}/service/status", qos=1)
                await _until(c, lambda m, f=f: m.topic.matches(f"fm2gcs/{f}/service/status") and _json(m)["status"] == "online")
            t0 = time.time() + 30
            first = await _plan(c, "a", "pa", t0)
            assert first["status"] == "result" and first["delay_s"] == 0.0
            await c.subscribe("fm2gcs/a/trajectories/pa", qos=1)
            tr = await _until(c, lambda m: m.topic.matches("fm2gcs/a/trajectories/pa"), 10)
            assert tr.retain and _json(tr)["t_unix_s"][0] == round(t0, 3)
            # the same route at the same time from fleet b: delayed until 30 m apart (5 m/s: 10 s steps)
            second = await _plan(c, "b", "pb", t0)
            assert second["status"] == "result" and second["delay_s"] == 10.0, second
            assert "delayed 10 s to keep clear" in second["detail"]
            # fleet c may not wait: refused, naming where and when
            third = await _plan(c, "c", "pc", t0)
            assert third["status"] == "error"
            assert "m from fleet " in third["detail"] and " N, " in third["detail"] and "Z (safe distance 30 m" in third["detail"]
            # b sees a's trajectory
            await _ask(c, {"id": "sb", "action": "status"}, b"sb", "b")
            st = await _until(c, lambda m: m.topic.matches(REPLIES) and m.properties.CorrelationData == b"sb", 10)
            assert "a/pa" in _json(st)["other_trajectories"]
            # a later plan of a, well after both, is not delayed
            late = await _plan(c, "a", "pa2", t0 + 3600)
            assert late["status"] == "result" and late["delay_s"] == 0.0
    finally:
        stop_all(*services)


def _trajectory(fleet: str, plan_id: str, points: int, start: float) -> bytes:
    return json.dumps({"fleet": fleet, "id": plan_id, "t_unix_s": [start + k for k in range(points)],
                       "lla": [[47.38 + k * 1e-5, 8.52, 500.0] for k in range(points)]}).encode()


async def test_other_fleets_trajectories_are_kept_within_the_configured_bounds_and_own_ones_cleared_when_over(
        broker, tmp_path):
    cfg = tmp_path / "a.toml"
    cfg.write_text("max_other_trajectories = 3\nmax_other_points = 1000\n")
    service = serve_process(broker.port, free_udp_port(), "a", "--config", str(cfg))
    try:
        async with _client(broker.port, "client") as c:
            await c.subscribe(REPLIES, qos=1)
            await c.subscribe("fm2gcs/a/service/status", qos=1)
            await _until(c, lambda m: m.topic.matches("fm2gcs/a/service/status") and _json(m)["status"] == "online")
            now = time.time()
            for k in range(5):  # one client's flood of retained trajectories: 3 kept
                await c.publish(f"fm2gcs/x/trajectories/t{k}", _trajectory("x", f"t{k}", 100, now), qos=1, retain=True)
            await c.publish("fm2gcs/y/trajectories/big", _trajectory("y", "big", 2000, now), qos=1, retain=True)
            await c.publish("fm2gcs/y/trajectories/old", _trajectory("y", "old", 10, now - 3600), qos=1, retain=True)
            for k in range(40):
                await _ask(c, {"id": f"s{k}", "action": "status"}, f"s{k}".encode(), "a")
                st = _json(await _until(c, lambda m, k=k: m.topic.matches(REPLIES)
                                        and m.properties.CorrelationData == f"s{k}".encode(), 10))
                counted = st["counters"].get("other_trajectories_refused_full", 0) + \
                    st["counters"].get("other_trajectories_expired", 0)
                if counted >= 4:
                    break
            assert st["other_trajectories"] == ["x/t0", "x/t1", "x/t2"], st
            assert st["counters"]["other_trajectories_refused_full"] == 3  # x/t3, x/t4 and y/big (too many points)
            assert st["counters"]["other_trajectories_expired"] == 1       # y/old, over an hour ago
            # a plan of its own that is over already: published retained, then cleared from the broker
            await c.subscribe("fm2gcs/a/trajectories/past", qos=1)
            await _ask(c, {"id": "past", **ROUTE, "start_at_unix_s": now - 3600}, b"past", "a")
            answers, published = [], []

            def seen(m) -> bool:
                if m.topic.matches(REPLIES) and m.properties.CorrelationData == b"past":
                    answers.append(_json(m)["status"])
                if m.topic.matches("fm2gcs/a/trajectories/past"):
                    published.append(bytes(m.payload))
                return b"" in published and "result" in answers
            await _until(c, seen, 60)
            assert published[0] and json.loads(published[0])["id"] == "past" and published[1:] == [b""], published
        async with _client(broker.port, "late") as late:  # the broker holds it no more
            await late.subscribe("fm2gcs/a/trajectories/+", qos=1)
            await late.subscribe("fm2gcs/a/service/status", qos=1)
            seen = []
            try:
                async with asyncio.timeout(2.0):
                    async for m in late.messages:
                        seen.append(str(m.topic))
            except TimeoutError:
                pass
            assert "fm2gcs/a/trajectories/past" not in seen and "fm2gcs/a/service/status" in seen
    finally:
        stop_all(service)
