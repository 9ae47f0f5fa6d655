"""``fm2gcs bench workers``: plans per minute with 1 and 2 ``fm2gcs worker`` processes behind one
``fm2gcs serve`` (planning on the bus only), through a mosquitto started for the run on a free port:
the same batch of paper-x2 plans (3.46 M cells) asked at once, timed from the first request to the
last result."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gcs.errors import GcsError

PLANS = 8
X2 = {"action": "plan", "scenario": "paper-x2", "start": [60, 80, 50], "goal": [224, 80, 60]}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _mosquitto(folder: Path, port: int) -> subprocess.Popen:
    exe = shutil.which("mosquitto") or ("/usr/sbin/mosquitto" if os.path.exists("/usr/sbin/mosquitto") else None)
    if exe is None:
        raise GcsError("bench workers needs mosquitto (apt-get install mosquitto)")
    conf = folder / "mosquitto.conf"
    conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\nset_tcp_nodelay true\n")
    proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end = time.monotonic() + 10
    while time.monotonic() < end:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return proc
        except OSError:
            time.sleep(0.05)
    proc.kill()
    raise GcsError("mosquitto did not start")


@contextlib.contextmanager
def service_and_sim(broker_port: int, fleet: str, vehicles: int, *extra: str):
    """``fm2gcs serve`` for ``fleet`` (planning on the bus only) and a simulator process with ``vehicles``
    sending to it, both started for a benchmark (the service's Popen yielded) and stopped afterwards."""
    import multiprocessing as mp

    from gcs.cli.bench import _sim_child

    gcs_port = _free_port()
    svc = _fm2gcs("serve", "--fleet", fleet, "--connect", f"udpin://127.0.0.1:{gcs_port}", "--broker-port",
                  str(broker_port), "--plan-processes", "0", *extra)
    ctx = mp.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    sim = ctx.Process(target=_sim_child, args=(vehicles, gcs_port, ready, stop), daemon=True)
    sim.start()
    try:
        ready.wait(60)
        yield svc
    finally:
        stop.set()
        sim.join(timeout=10)
        svc.terminate()
        svc.wait(timeout=15)


@contextlib.contextmanager
def bench_broker():
    """A mosquitto for one benchmark run, on a free port (yielded), stopped afterwards."""
    with tempfile.TemporaryDirectory() as tmp:
        port = _free_port()
        broker = _mosquitto(Path(tmp), port)
        try:
            yield port
        finally:
            broker.terminate()
            broker.wait(timeout=10)


def _fm2gcs(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "-q", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


async def _batch(port: int, fleet: str, n: int) -> float:
    import aiomqtt

    async with aiomqtt.Client("127.0.0.1", port, protocol=aiomqtt.ProtocolVersion.V5, identifier="bench") as c:
        await c.subscribe(f"fm2gcs/{fleet}/replies/bench", qos=1)
        t0 = time.perf_counter()
        for k in range(n):
            await c.publish(f"fm2gcs/{fleet}/requests", json.dumps({"id": f"b{k}", "reply_to": f"fm2gcs/{fleet}/replies/bench", **X2}),
                            qos=1)
        done = set()
        async for m in c.messages:
            a = json.loads(m.payload)
            if a["status"] == "error":
                raise GcsError(f"bench plan {a['id']}: {a['detail']}")
            if a["status"] == "result":
                done.add(a["id"])
                if len(done) == n:
                    return time.perf_counter() - t0


def _with_workers(port: int, workers: int) -> float:
    fleet = f"bench{workers}"
    procs = [_fm2gcs("serve", "--fleet", fleet, "--connect", f"udpin://127.0.0.1:{_free_port()}", "--broker-port",
                     str(port), "--plan-processes", "0", "--plan-retry-s", "600")]
    procs += [_fm2gcs("worker", "--fleet", fleet, "--broker-port", str(port), "--name", f"w{k}") for k in range(workers)]
    try:
        time.sleep(4.0)  # the service and the workers connected and subscribed
        asyncio.run(asyncio.wait_for(_batch(port, fleet, 1), 120))  # every worker's first process warmed... one of them
        return asyncio.run(asyncio.wait_for(_batch(port, fleet, PLANS), 600))
    finally:
        for p in procs:
            p.terminate()
            p.wait(timeout=15)


def bench_workers(args) -> dict:
    """The benchmark (see the module docstring)."""
    quiet = getattr(args, "json", False)
    out = {"benchmark": "workers", "plans": PLANS, "grid": "paper-x2 (240 x 180 x 80)", "runs": []}
    with bench_broker() as port:
        for workers in (1, 2):
            secs = _with_workers(port, workers)
            row = {"workers": workers, "seconds": round(secs, 2), "plans_per_minute": round(PLANS * 60 / secs, 1)}
            out["runs"].append(row)
            if not quiet:
                print(f"{workers} worker{'s' if workers > 1 else ''}: {PLANS} plans in {secs:.1f} s = "
                      f"{row['plans_per_minute']:.1f} plans per minute", flush=True)
    one, two = out["runs"]
    out["speedup_2_over_1"] = round(two["plans_per_minute"] / one["plans_per_minute"], 2)
    if not quiet:
        print(f"2 workers / 1 worker = {out['speedup_2_over_1']:.2f}x (on {os.cpu_count()} cores)")
    return out
