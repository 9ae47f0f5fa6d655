"""``fm2gcs bench``: speed and memory measured side by side in one run, printed as ratios.

Each benchmark returns a plain dict (printed as JSON with ``--json``) and prints a table otherwise.
"""

from __future__ import annotations

import multiprocessing as mp
import time

import numpy as np




class _Sink:
    """A UDP socket that receives and counts every vehicle's telemetry (the ground's side)."""

    def __init__(self):
        self.packets = 0
        self.bytes = 0

    def connection_made(self, transport):
        self.transport = transport

    def datagram_received(self, data, addr):
        self.packets += 1
        self.bytes += len(data)

    def error_received(self, exc):
        pass

    def connection_lost(self, exc):
        pass


async def _run_sim_fleet(n: int, seconds: float) -> dict:
    import asyncio

    from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts, line_of_homes

    loop = asyncio.get_running_loop()
    transport, sink = await loop.create_datagram_endpoint(_Sink, local_addr=("127.0.0.1", 0))
    port = transport.get_extra_info("sockname")[1]
    cfg = SimConfig(line_of_homes(n, DEFAULT_HOME, 5.0), tuple(VehiclePorts(0, port, 0, port) for _ in range(n)),
                    physics_hz=50.0, preflight_s=0.0)
    try:
        async with Simulator(cfg) as sim:
            await asyncio.sleep(0.5)  # settle
            sent = lambda: sum(l.counters.tx_packets for v in sim.vehicles for l in v.links.values())  # noqa: E731
            t0, c0, k0, l0, p0, x0 = time.perf_counter(), time.process_time(), sim.ticks, sim.late_ticks, sink.packets, sent()
            s0 = sim.now()
            await asyncio.sleep(seconds)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            ticks, late = sim.ticks - k0, sim.late_ticks - l0
            sim_s = sim.now() - s0
            tx = sent() - x0
    finally:
        transport.close()
    return {"vehicles": n, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "cpu_share_of_one_core": round(cpu / wall, 3),
            "ticks": ticks, "expected_ticks": int(round(sim_s * 50)), "late_ticks": late,
            "tick_rate_hz": round(ticks / wall, 2), "real_time": ticks >= 0.98 * sim_s * 50,
            "telemetry_sent_per_s": round(tx / wall, 1), "received_by_sink_per_s": round((sink.packets - p0) / wall, 1)}


def bench_sim(args) -> dict:
    """1, 10, 50 and 100 vehicles at 50 Hz physics with their telemetry on both links."""
    import asyncio

    seconds = 5.0
    out = {"benchmark": "sim", "physics_hz": 50.0, "seconds_each": seconds, "fleets": []}
    quiet = getattr(args, "json", False)
    for n in (1, 10, 50, 100):
        row = asyncio.run(_run_sim_fleet(n, seconds))
        out["fleets"].append(row)
        if not quiet:
            print(f"{n:>4} vehicles: {row['tick_rate_hz']:6.2f} ticks/s of 50, CPU {row['cpu_share_of_one_core'] * 100:5.1f}% "
                  f"of one core, {row['telemetry_sent_per_s']:8.0f} packets/s sent, real time: {'yes' if row['real_time'] else 'NO'}")
    out["target_100_in_real_time_on_one_core"] = bool(out["fleets"][-1]["real_time"])
    return out


def _sim_child(n: int, gcs_port: int, ready, stop) -> None:
    """A simulator process: ``n`` vehicles on OS-chosen ports, GCS links sending to ``gcs_port``."""
    import asyncio

    from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts, line_of_homes

    async def run():
        cfg = SimConfig(line_of_homes(n, DEFAULT_HOME, 5.0), tuple(VehiclePorts(0, gcs_port, None, None) for _ in range(n)),
                        preflight_s=0.0)
        async with Simulator(cfg):
            ready.set()
            while not stop.is_set():
                await asyncio.sleep(0.1)

    asyncio.run(run())


async def _stream_to_fleet(n: int, seconds: float, rate_hz: float, background=None) -> dict:
    """Stream setpoints to ``n`` vehicles of a simulator in another process for ``seconds``; ``background()``
    (a coroutine factory) runs alongside during the measured window, its result under ``background``."""
    import asyncio

    from gcs.vehicles.link import MavlinkSocket
    from gcs.vehicles.offboard import Hold, OffboardStreamer, jitter_ms

    async with MavlinkSocket("udpin://127.0.0.1:0") as sock:
        ctx = mp.get_context("spawn")
        ready, stop = ctx.Event(), ctx.Event()
        child = ctx.Process(target=_sim_child, args=(n, sock.local_port, ready, stop), daemon=True)
        child.start()
        try:
            links = await sock.wait_vehicles(n, timeout_s=60.0)
            for link in links:
                await link.wait_until(lambda t: t.local_ned_m is not None, 10.0, "reporting a position")
            async with OffboardStreamer(rate_hz=rate_hz, keep_times=True) as streamer:
                for link in links:
                    streamer.set_source(link, Hold(link.telemetry.local_ned_m))
                await asyncio.sleep(1.0)  # settle
                streamer.send_times_s.clear()
                t0, c0, rx0 = time.perf_counter(), time.process_time(), sock.counters.rx_packets
                side = asyncio.get_running_loop().create_task(background()) if background else None
                await asyncio.sleep(seconds)
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                rx = sock.counters.rx_packets - rx0
                side_result = None
                if side is not None:
                    side.cancel()
                    side_result = await asyncio.gather(side, return_exceptions=True)
            j = np.concatenate([jitter_ms(t, 1.0 / rate_hz) for t in streamer.send_times_s.values()])
            sent = sum(len(t) for t in streamer.send_times_s.values())
        finally:
            stop.set()
            child.join(timeout=10)
            if child.is_alive():
                child.kill()
    return {"vehicles": n, "rate_hz": rate_hz, "seconds": round(wall, 2), "setpoints_sent": sent,
            "setpoint_rate_per_vehicle_hz": round(sent / n / wall, 2),
            "jitter_p50_ms": round(float(np.percentile(j, 50)), 3), "jitter_p99_ms": round(float(np.percentile(j, 99)), 3),
            "jitter_max_ms": round(float(j.max()), 3), "gcs_cpu_share_of_one_core": round(cpu / wall, 3),
            "telemetry_received_per_s": round(rx / wall, 1),
            **({"background": side_result[0]} if background else {})}


def bench_link(args) -> dict:
    """One GCS process streaming 20 Hz setpoints to 10 and 50 simulated vehicles (the simulator in another
    process), while it also takes in all their telemetry: the period's jitter and the GCS's CPU; then
    verified mission uploads over a clean and a lossy link (:mod:`gcs.cli.bench_uploads`)."""
    import asyncio

    seconds, rate = 10.0, 20.0
    out = {"benchmark": "link", "rate_hz": rate, "seconds_each": seconds, "fleets": []}
    quiet = getattr(args, "json", False)
    for n in (10, 50):
        row = asyncio.run(_stream_to_fleet(n, seconds, rate))
        out["fleets"].append(row)
        if not quiet:
            print(f"{n:>3} vehicles at {rate:g} Hz: {row['setpoint_rate_per_vehicle_hz']:5.2f} setpoints/s each, "
                  f"jitter p50 {row['jitter_p50_ms']:.2f} ms, p99 {row['jitter_p99_ms']:.2f} ms "
                  f"(max {row['jitter_max_ms']:.1f}), GCS CPU {row['gcs_cpu_share_of_one_core'] * 100:.1f}% of one core, "
                  f"{row['telemetry_received_per_s']:.0f} telemetry packets/s in")
    p99 = out["fleets"][-1]["jitter_p99_ms"]
    out["target_p99_ms"] = 10.0
    out["p99_over_target_at_50"] = round(p99 / 10.0, 3)
    out["target_met"] = p99 <= 10.0
    if not quiet:
        print(f"p99 at 50 vehicles / target 10 ms = {out['p99_over_target_at_50']:.2f}: "
              f"{'met' if out['target_met'] else 'NOT met'}")
    from gcs.cli.bench_uploads import bench_lossy_uploads

    out["mission_uploads"] = bench_lossy_uploads(getattr(args, "uploads", 50), quiet)
    return out


def bench_formation(args) -> dict:
    """Per-cycle time (and per vehicle) with a leader and 2..99 followers (fast; faithful up to 4, same run;
    a shape the planner refuses is timed with the separation check off, and says why), the whole
    Case 1 and Case 2, and the ratios against the paper's MATLAB figures."""
    from gcs.report.formation_report import PAPER_PER_CYCLE_S, PAPER_TOTAL_S, run_case, time_cycles
    from planner.scenarios import shape_for
    from planner.formation import Engine

    quiet = getattr(args, "json", False)
    timed_cycles = 6
    out: dict = {"benchmark": "formation", "timed_cycles": timed_cycles, "per_cycle": [], "cases": {}}
    for nf in (2, 3, 4, 8, 16, 32, 64, 99):
        fast_s, why = time_cycles("case1", nf, Engine.FAST, timed_cycles)
        row = {"followers": nf, "shape": shape_for(nf).name, "fast_s": round(fast_s, 5),
               "fast_ms_per_vehicle": round(fast_s * 1000 / (nf + 1), 3), "plan_refused": why}
        if nf <= 4:
            slow_s, _ = time_cycles("case1", nf, Engine.FAITHFUL, 3)
            row["faithful_s"] = round(slow_s, 4)
            row["fast_speedup_over_faithful"] = round(slow_s / fast_s, 1)
            row["paper_s"] = PAPER_PER_CYCLE_S[nf]
            row["paper_over_fast"] = round(PAPER_PER_CYCLE_S[nf] / fast_s, 1)
        out["per_cycle"].append(row)
        if not quiet:
            extra = (f", faithful {row['faithful_s'] * 1000:.0f} ms ({row['fast_speedup_over_faithful']:.0f}x), paper "
                     f"{row['paper_s']:.2f} s ({row['paper_over_fast']:.0f}x)" if nf <= 4 else "")
            refused = f" (plan refused: {why})" if why else ""
            print(f"leader + {nf:>2} followers ({row['shape']}): fast {row['fast_s'] * 1000:7.2f} ms per cycle "
                  f"({row['fast_ms_per_vehicle']:.2f} ms a vehicle){extra}{refused}", flush=True)
    for case in ("case1", "case2"):
        t0 = time.perf_counter()
        fp = run_case(case)
        wall = time.perf_counter() - t0
        out["cases"][case] = {"wall_s": round(wall, 3), "cycles": len(fp.cycles), "paper_s": PAPER_TOTAL_S[case],
                              "paper_over_ours": round(PAPER_TOTAL_S[case] / wall, 1)}
        if not quiet:
            print(f"whole {case}: {wall:.2f} s ({len(fp.cycles)} cycles); paper {PAPER_TOTAL_S[case]} s: "
                  f"{PAPER_TOTAL_S[case] / wall:.0f}x faster", flush=True)
    rows = {r["followers"]: r for r in out["per_cycle"]}
    per_follower = [rows[n]["fast_s"] / (n + 1) for n in (2, 4, 8, 16, 32)]
    out["targets"] = {
        "fast_per_cycle_4_followers_le_20ms": rows[4]["fast_s"] <= 0.020,
        "whole_case_le_3s": all(c["wall_s"] <= 3.0 for c in out["cases"].values()),
        "fast_ge_50x_faithful": all(rows[n]["fast_speedup_over_faithful"] >= 50 for n in (2, 3, 4)),
        "per_vehicle_cycle_ms_2_to_32": [round(x * 1000, 3) for x in per_follower],
        # linear growth: the cost per vehicle stays flat (a ratio near 1) from 4 to 32 followers
        "per_vehicle_cost_32_over_4": round(per_follower[-1] / per_follower[1], 2),
    }
    if not quiet:
        print("targets: " + ", ".join(f"{k} {v}" for k, v in out["targets"].items()))
    return out


def bench_planner_run(args) -> dict:
    """:func:`gcs.cli.bench_planner.bench_planner`."""
    from gcs.cli.bench_planner import bench_planner

    return bench_planner(args)


def _bench_serve(args) -> dict:
    from gcs.cli.bench_service import bench_plan_while_streaming

    return bench_plan_while_streaming(args, _stream_to_fleet)


def _bench_workers(args) -> dict:
    from gcs.cli.bench_workers import bench_workers

    return bench_workers(args)


def _bench_mqtt(args) -> dict:
    from gcs.cli.bench_mqtt import bench_mqtt

    return bench_mqtt(args)


def _bench_fuzz(args) -> dict:
    from gcs.cli.bench_fuzz import bench_fuzz

    return bench_fuzz(args)


def _bench_replan(args) -> dict:
    from gcs.cli.bench_replan import bench_replan

    return bench_replan(args)


def _bench_web(args) -> dict:
    from gcs.cli.bench_web import bench_web

    return bench_web(args)


def _bench_swarm(args) -> dict:
    from gcs.cli.bench_swarm import bench_swarm

    return bench_swarm(args)


def _bench_fleet_flight(args) -> dict:
    from gcs.cli.bench_fleet_flight import bench_fleet_flight

    return bench_fleet_flight(args)


def _bench_transfer(args) -> dict:
    from gcs.cli.bench_transfer import bench_transfer

    return bench_transfer(args)


BENCHES = {"swarm": _bench_swarm, "fleet-flight": _bench_fleet_flight, "transfer": _bench_transfer, "serve": _bench_serve, "workers": _bench_workers, "mqtt": _bench_mqtt, "planner": bench_planner_run, "sim": bench_sim, "link": bench_link, "formation": bench_formation,
           "fuzz": _bench_fuzz, "replan": _bench_replan, "web": _bench_web}
