"""Who may do what, by the broker's own means: a mosquitto password file and ACL file (a telemetry-only
user reads the fleet, and its commands never reach the service or a vehicle), and TLS to the broker
with a self-signed certificate."""

import asyncio
import subprocess

import aiomqtt
import pytest

from tests.gcs.conftest import sim_process
from tests.gcs.service.conftest import Broker, free_tcp_port, free_udp_port, serve_process
from tests.gcs.service.test_serve import _json, _until

FLEET = "secure"
USERS = {"gcs": "gcs-secret", "viewer": "viewer-secret", "operator": "op-secret"}
ACL = f"""user gcs
topic readwrite fm2gcs/#
topic write me/#
user viewer
topic read fm2gcs/{FLEET}/#
user operator
topic write fm2gcs/{FLEET}/requests
topic read me/#
topic write me/#
"""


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
    sim = sim_process("--vehicles", "1", "--speed", "4", "--preflight-s", "0.5", "--gcs-port-base", str(free_udp_port()),
                      "--gcs-remote", str(port), "--api-port-base", str(free_udp_port()),
                      "--api-remote-base", str(free_udp_port()))
    svc = serve_process(broker.port, port, FLEET, "--broker-username", "gcs", "--broker-password-file",
                        str(tmp / "gcs.pass"))
    try:
        async with _login(broker.port, "viewer", "viewer") as v:
            await v.subscribe(f"fm2gcs/{FLEET}/#", qos=1)
            await _until(v, lambda m: m.topic.matches(f"fm2gcs/{FLEET}/vehicles/1/state"), 20)  # it reads
            await v.publish(f"fm2gcs/{FLEET}/requests", b'{"id": "v1", "action": "hold", "vehicle": 1, '
                            b'"reply_to": "fm2gcs/secure/responses"}', qos=1)  # the broker drops it
            async with _login(broker.port, "operator", "operator") as op:
                await op.subscribe("me/answers", qos=1)
                await op.publish(f"fm2gcs/{FLEET}/requests", b'{"id": "o1", "action": "status", "reply_to": "me/answers"}',
                                 qos=1)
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
