"""Who may do what, by the broker's own means: a mosquitto password file and ACL file (a telemetry-only
user reads the fleet, and its commands never reach the service or a vehicle), and TLS to the broker
with a self-signed certificate."""

import asyncio
import json
import subprocess
from pathlib import Path

import aiomqtt
import pytest

from tests.gcs.conftest import sim_process
from tests.gcs.service.conftest import Broker, free_tcp_port, free_udp_port, serve_process
from tests.gcs.service.test_serve import _json, _until

FLEET = "secure"
USERS = {"gcs": "gcs-secret", "viewer": "viewer-secret", "operator": "op-secret"}


def readme_acl() -> str:
    """The ACL file of the README's service section (the one users are told to start from)."""
    text = (Path(__file__).parents[3] / "README.md").read_text()
    start = text.index("# mosquitto acl_file:")
    return text[start:text.index("```", start)]


ACL = readme_acl()


@pytest.fixture
def secured(tmp_path):
    passwd = tmp_path / "passwd"
    for user, password in USERS.items():
        subprocess.run(["mosquitto_passwd", "-b"] + (["-c"] if not passwd.exists() else []) + [str(passwd), user, password],
                       check=True, capture_output=True)
    (tmp_path / "acl").write_text(ACL)
    b = Broker(tmp_path, free_tcp_port(), f"password_file {passwd}\nacl_file {tmp_path / 'acl'}\n", anonymous=False)
    b.start()
    (tmp_path / "gcs.pass").write_text(USERS["gcs"])
    yield b, tmp_path
    b.stop()


def _login(port: int, user: str, name: str) -> aiomqtt.Client:
    return aiomqtt.Client("127.0.0.1", port, identifier=name, username=user, password=USERS[user],
                          protocol=aiomqtt.ProtocolVersion.V5, timeout=5)


async def test_a_telemetry_only_user_reads_but_its_commands_never_arrive(secured):
    broker, tmp = secured
    port = free_udp_port()
    sim = sim_process("--vehicles", "1", "--speed", "4", "--preflight-s", "0.5", "--gcs-port-base", "0",
                      "--gcs-remote", str(port), "--no-api-link")
    svc = serve_process(broker.port, port, FLEET, "--broker-username", "gcs", "--broker-password-file",
                        str(tmp / "gcs.pass"))
    try:
        async with _login(broker.port, "viewer", "viewer") as v:
            await v.subscribe(f"fm2gcs/{FLEET}/#", qos=1)
            await _until(v, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/1/state"), 20)  # it reads
            await v.publish(f"fm2gcs/{FLEET}/requests", b'{"id": "v1", "action": "hold", "vehicle": 1, '
                            b'"reply_to": "fm2gcs/secure/responses"}', qos=1)  # the broker drops it
            async with _login(broker.port, "operator", "operator") as op:
                await op.subscribe(f"fm2gcs/{FLEET}/replies/op", qos=1)
                await op.publish(f"fm2gcs/{FLEET}/requests", b'{"id": "o1", "action": "status", '
                                 b'"reply_to": "fm2gcs/secure/replies/op"}', qos=1)
                a = await _until(op, lambda m: True, 20)
                assert _json(a)["id"] == "o1" and _json(a)["status"] == "result"
            with pytest.raises(asyncio.TimeoutError):  # no answer to the viewer's command, ever
                await _until(v, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/responses"), 3)
        # and a stranger cannot even connect
        with pytest.raises(aiomqtt.MqttError):
            async with aiomqtt.Client("127.0.0.1", broker.port, username="viewer", password="wrong", timeout=5):
                pass
    finally:
        svc.terminate()
        assert svc.wait(timeout=15) == 0
        sim.terminate()
        sim.wait(timeout=15)
    async with _login(broker.port, "viewer", "late") as v:
        await v.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
        counters = _json(await _until(v, lambda m: True, 5))["counters"]
    assert counters["requests_received"] == 1  # the operator's only: the viewer's never reached the service


def _self_signed(tmp) -> tuple:
    key, cert = tmp / "server.key", tmp / "server.crt"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1", "-keyout", str(key), "-out", str(cert)],
                   check=True, capture_output=True)
    return key, cert


async def test_tls_to_the_broker_with_a_self_signed_certificate(tmp_path):
    key, cert = _self_signed(tmp_path)
    broker = Broker(tmp_path, free_tcp_port(), f"certfile {cert}\nkeyfile {key}\n")
    broker.start()
    svc = serve_process(broker.port, free_udp_port(), FLEET, "--broker-tls-ca-file", str(cert))
    try:
        async with aiomqtt.Client("127.0.0.1", broker.port, tls_params=aiomqtt.TLSParameters(ca_certs=str(cert)),
                                  protocol=aiomqtt.ProtocolVersion.V5, timeout=5) as c:
            await c.subscribe(f"fm2gcs/{FLEET}/service/status", qos=1)
            assert _json(await _until(c, lambda m: True, 20))["status"] == "online"
        with pytest.raises(aiomqtt.MqttError):  # plain TCP to the TLS listener gets nowhere
            async with aiomqtt.Client("127.0.0.1", broker.port, timeout=3):
                pass
    finally:
        svc.terminate()
        svc.wait(timeout=15)
        broker.stop()


async def test_a_requester_cannot_name_where_the_service_writes_nor_break_it_with_topic_characters(secured):
    """Under the README's ACL, an operator (who may write only the fleet's requests): answers never go to a
    topic outside the fleet's replies tree (the service's status, a vehicle's, another fleet's requests);
    ids that would be topic wildcards or levels are refused and the service stays up; a client that takes
    the service's client id is noticed and logged."""
    broker, tmp = secured
    (tmp / "serve.toml").write_text('client_id = "svc-fixed"\n')
    svc = serve_process(broker.port, free_udp_port(), FLEET, "--broker-username", "gcs", "--broker-password-file",
                        str(tmp / "gcs.pass"), "--config", str(tmp / "serve.toml"))
    try:
        async with _login(broker.port, "operator", "operator") as op:
            await op.subscribe(f"fm2gcs/{FLEET}/#", qos=1)
            await _until(op, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/service/status"), 20)
            for k, reply in enumerate([f"fm2gcs/{FLEET}/service/status", f"fm2gcs/{FLEET}/vehicles/1/status",
                                       "fm2gcs/g/requests", "me/answers", f"fm2gcs/{FLEET}/replies"]):
                await op.publish(f"fm2gcs/{FLEET}/requests", json.dumps({"id": f"d{k}", "action": "status",
                                                                          "reply_to": reply}), qos=1)
                a = await _until(op, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/responses") and _json(m)["id"] == f"d{k}", 10)
                assert _json(a)["status"] == "error" and "is not under fm2gcs/secure/replies/" in _json(a)["detail"], _json(a)
            for k, rid in enumerate(["p#1", "p+2", "x#", "$SYS", "a/b", "", "a" * 65, "a\u0000b"]):
                await op.publish(f"fm2gcs/{FLEET}/requests", json.dumps({"id": rid, "action": "plan", "start": [30, 40, 25],
                                                                          "goal": [48, 40, 26]}), qos=1)
                a = await _until(op, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/responses"), 10)
                assert _json(a)["status"] == "error" and "id" in _json(a)["detail"], (rid, _json(a))
            # the service is up and answers, and published nothing on a topic named by a request
            await op.publish(f"fm2gcs/{FLEET}/requests", json.dumps({"id": "ok", "action": "status",
                                                                      "reply_to": f"fm2gcs/{FLEET}/replies/op"}), qos=1)
            seen = []
            while True:
                m = await _until(op, lambda m: True, 10)
                seen.append(m)
                if m.topic.matches(f"fm2gcs/{FLEET}/replies/op"):
                    break
            assert _json(seen[-1])["status"] == "result" and svc.poll() is None
            for m in seen:
                if m.topic.matches(f"fm2gcs/{FLEET}/service/status") or m.topic.matches(f"fm2gcs/{FLEET}/vehicles/+/status"):
                    assert b'"id"' not in m.payload, m.payload
        async with _login(broker.port, "viewer", "svc-fixed"):  # takes the service's id: the service is thrown off
            await asyncio.sleep(1.0)
        assert svc.wait_for_line("another client is using this service's client id 'svc-fixed'", 20) is not None, \
            svc.tail()
    finally:
        assert svc.stop(30) == 0, svc.tail()
