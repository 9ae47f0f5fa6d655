"""``fm2gcs bench link``'s lossy part: mission uploads, each verified by a download, over a clean link
and over one losing 30 % of the packets each way (both with the same delay), side by side in one run."""

from __future__ import annotations

import asyncio
import sys
import time

import numpy as np

#: The links compared: the same delay, the lossy one also losing and duplicating packets.
CLEAN = dict(loss=0.0, delay_s=0.05, duplicate=0.0)
LOSSY = dict(loss=0.3, delay_s=0.05, duplicate=0.1)


async def _uploads(n: int, faults: dict, progress) -> dict:
    from gcs.errors import GcsError
    from gcs.protocol.geo import GeoPoint, NedFrame
    from gcs.vehicles import commands, mission
    from gcs.vehicles.link import MavlinkSocket
    from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts

    async with MavlinkSocket("udpin://127.0.0.1:0") as sock:
        async with Simulator(SimConfig((DEFAULT_HOME,), (VehiclePorts(0, sock.local_port, None, None),),
                                       preflight_s=0.2)) as sim:
            link = await sock.vehicle(1, 10.0)
            frame = NedFrame(DEFAULT_HOME)
            points = [GeoPoint(*map(float, frame.to_geodetic([10.0 * k, 5.0 * k, -20.0]))) for k in range(8)]
            items = mission.waypoint_mission(points, land=True)
            sim.set_faults(0, "gcs", **faults)
            times, failures, commands_ok = [], [], 0
            for k in range(n):
                t0 = time.monotonic()
                try:
                    await mission.upload_verified(link, items)
                    times.append(time.monotonic() - t0)
                except GcsError as e:
                    failures.append(str(e))
                try:
                    await commands.send_command(link, 512, (148,))  # REQUEST_MESSAGE: a command round trip
                    commands_ok += 1
                except GcsError:
                    pass
                progress(k + 1, n)
            held = sim.vehicles[0].ap.missions[0]
            right = len(held) == len(items) and all(a.kept_as(b.as_px4_returns()) for a, b in zip(items, held))
            counters = sim.vehicles[0].links["gcs"].counters
    t = np.array(times) if times else np.array([np.nan])
    return {"uploads": n, "verified": len(times), "failures": failures[:3], "commands_acked": commands_ok,
            "vehicle_holds_the_mission": right, "mean_s": round(float(t.mean()), 3),
            "p90_s": round(float(np.percentile(t, 90)), 3), "max_s": round(float(t.max()), 3),
            "items": len(items), "packets_dropped_by_the_link": counters.dropped,
            "measured_loss_ratio": round(link.loss_ratio, 3)}


def bench_lossy_uploads(n: int, quiet: bool) -> dict:
    """``n`` verified uploads over the clean and the lossy link; the time ratio (target < 3)."""
    def progress(name):
        def say(k, total):
            if not quiet and sys.stderr.isatty():
                print(f"\r  {name}: {k}/{total} uploads", end="" if k < total else "\n", file=sys.stderr, flush=True)
        return say

    clean = asyncio.run(_uploads(n, CLEAN, progress("clean link")))
    lossy = asyncio.run(_uploads(n, LOSSY, progress("30 % loss each way")))
    ratio = lossy["mean_s"] / clean["mean_s"]
    out = {"clean": {**CLEAN, **clean}, "lossy": {**LOSSY, **lossy}, "time_ratio": round(ratio, 2),
           "target_ratio": 3.0, "target_met": bool(ratio < 3.0 and lossy["verified"] == n)}
    if not quiet:
        for name, r in (("clean link", clean), ("30 % loss each way, 10 % duplicated", lossy)):
            print(f"{name} (delay 50 ms): {r['verified']}/{n} uploads of {r['items']} items verified, "
                  f"mean {r['mean_s']:.2f} s, p90 {r['p90_s']:.2f} s, max {r['max_s']:.2f} s; "
                  f"{r['commands_acked']}/{n} commands acked; link dropped {r['packets_dropped_by_the_link']} packets")
        print(f"lossy / clean upload time = {ratio:.2f} (target < 3): {'met' if out['target_met'] else 'NOT met'}")
    return out
