"""A real mosquitto on a free loopback port (Debian's ``mosquitto``; ``.ci/run`` installs it), and
``fm2gcs serve`` in its own process."""

import os
import shutil
import socket
import subprocess
import time

import pytest

from tests.processes import Started, fm2gcs
from tests.sim.conftest import free_udp_port


def free_tcp_port() -> int:
    """A TCP port the OS says is free on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mosquitto_binary() -> str:
    found = shutil.which("mosquitto") or ("/usr/sbin/mosquitto" if os.path.exists("/usr/sbin/mosquitto") else None)
    if found is None:
        pytest.fail("mosquitto is not installed: apt-get install mosquitto (.ci/run does)")
    return found


class Broker:
    """A mosquitto process on ``port``; :meth:`stop` and :meth:`start` again on the same port."""

    def __init__(self, tmp_path, port: int, extra: str = "", anonymous: bool = True) -> None:
        self.port = port
        self.conf = tmp_path / "mosquitto.conf"
        # as root, mosquitto would drop to its own user, which cannot read files in the test's private folder
        keep_user = "user root\n" if os.geteuid() == 0 else ""
        self.conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous {'true' if anonymous else 'false'}\n"
                             f"persistence false\nset_tcp_nodelay true\n{keep_user}{extra}")
        self.proc = None

    def start(self) -> None:
        self.proc = subprocess.Popen([mosquitto_binary(), "-c", str(self.conf)], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        end = time.monotonic() + 10
        while time.monotonic() < end:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.2).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError(f"mosquitto did not listen on {self.port} within 10 s")

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.wait(timeout=10)
            self.proc = None


@pytest.fixture
def broker(tmp_path):
    b = Broker(tmp_path, free_tcp_port())
    b.start()
    yield b
    b.stop()


def serve_process(broker_port: int, mavlink_port: int, fleet: str, *extra: str) -> Started:
    """``fm2gcs serve`` listening for vehicles on ``mavlink_port``, started as a user starts it."""
    return fm2gcs("serve", "--fleet", fleet, "--connect", f"udpin://127.0.0.1:{mavlink_port}", "--broker-host",
                  "127.0.0.1", "--broker-port", str(broker_port), "--state-rate-hz", "5", *extra)


def worker_process(broker_port: int, fleet: str, name: str, *extra: str) -> Started:
    """``fm2gcs worker`` for ``fleet``, started as a user starts it, in a process group of its own (so that a
    test can kill it with its planning processes, as a machine that dies)."""
    return fm2gcs("worker", "--fleet", fleet, "--broker-host", "127.0.0.1", "--broker-port", str(broker_port),
                  "--name", name, *extra, start_new_session=True)


__all__ = ["worker_process", "Broker", "broker", "free_tcp_port", "free_udp_port", "serve_process"]
