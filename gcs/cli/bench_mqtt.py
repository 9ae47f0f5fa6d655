"""``fm2gcs bench mqtt``: 50 and 200 simulated vehicles (their positions at 10 Hz) through ``fm2gcs serve``
and a mosquitto started for the run: the end-to-end latency from a position's arrival at the service to
a subscriber (p50, p99), state messages per second, and the service's CPU (from /proc)."""

from __future__ import annotations

import asyncio
import json
import os
import time
from pathlib import Path

import numpy as np

from gcs.cli.bench_workers import bench_broker, service_and_sim

TARGET_P99_MS = 50.0
TARGET_CPU = 0.25
SECONDS = 10.0


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def _listen(port: int, fleet: str, n: int, seconds: float) -> tuple[list[float], int]:
    import aiomqtt

    async with aiomqtt.Client("127.0.0.1", port, protocol=aiomqtt.ProtocolVersion.V5, identifier="bench-sub") as c:
        await c.subscribe(f"fm2gcs/{fleet}/vehicles/+/state", qos=0)
        seen: set[int] = set()
        async for m in c.messages:  # every vehicle heard first
            seen.add(json.loads(m.payload)["sysid"])
            if len(seen) == n:
                break
        lat, count, end = [], 0, time.monotonic() + seconds
        async for m in c.messages:
            now = time.time()
            s = json.loads(m.payload)
            if s["position_rx_unix_s"] is not None:
                lat.append((now - s["position_rx_unix_s"]) * 1000)
            count += 1
            if time.monotonic() > end:
                return lat, count


def _run(port: int, n: int) -> dict:
    fleet = f"load{n}"
    with service_and_sim(port, fleet, n, "--state-rate-hz", "10") as svc:
        c0, t0 = _cpu_s(svc.pid), time.monotonic()  # includes the wait until every vehicle is heard
        lat, count = asyncio.run(asyncio.wait_for(_listen(port, fleet, n, SECONDS), 120))
        wall, cpu = time.monotonic() - t0, _cpu_s(svc.pid) - c0
    a = np.array(lat)
    return {"vehicles": n, "states_per_s": round(count / SECONDS, 1), "latency_p50_ms": round(float(np.percentile(a, 50)), 2),
            "latency_p99_ms": round(float(np.percentile(a, 99)), 2), "service_cpu_share_of_one_core": round(cpu / wall, 3)}


def bench_mqtt(args) -> dict:
    """The benchmark (see the module docstring)."""
    quiet = getattr(args, "json", False)
    out = {"benchmark": "mqtt", "state_rate_hz": 10, "seconds": SECONDS, "fleets": []}
    with bench_broker() as port:
        for n in (50, 200):
            row = _run(port, n)
            out["fleets"].append(row)
            if not quiet:
                print(f"{n:>3} vehicles: {row['states_per_s']:7.1f} states/s to a subscriber, latency p50 "
                      f"{row['latency_p50_ms']:.2f} ms p99 {row['latency_p99_ms']:.2f} ms, service CPU "
                      f"{row['service_cpu_share_of_one_core'] * 100:.1f} % of one core", flush=True)
    r50 = out["fleets"][0]
    out["targets"] = {"p99_ms_max_at_50": TARGET_P99_MS, "cpu_max_at_50": TARGET_CPU,
                      "p99_met": r50["latency_p99_ms"] <= TARGET_P99_MS,
                      "cpu_met": r50["service_cpu_share_of_one_core"] <= TARGET_CPU}
    if not quiet:
        t = out["targets"]
        print(f"targets at 50 vehicles: p99 <= {TARGET_P99_MS:g} ms {'met' if t['p99_met'] else 'NOT met'}; "
              f"CPU <= {TARGET_CPU * 100:.0f} % {'met' if t['cpu_met'] else 'NOT met'}")
    return out
