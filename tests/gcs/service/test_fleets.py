"""Several ground stations on one broker: each sees the other's trajectories (and vehicles); a plan that
would come within the safe distance of another fleet's trajectory at the same time is delayed until it
keeps clear, or refused when no allowed delay does, the answer saying where and when."""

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
