"""``fm2gcs bench serve``: planning never stalls flying. One ground-station process streams 20 Hz setpoints
to 10 simulated vehicles (the simulator in another process) for 10 s, first alone, then while paper-x2
plans (3.46 M cells) run one after another in the service's planning process pool: the setpoint
period's jitter p50/p99 side by side, and the plans done."""

from __future__ import annotations

import asyncio
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

TARGET_P99_MS = 10.0
PLAN = {"id": "bench", "scenario": "paper-x2", "start": [60, 80, 50], "goal": [224, 80, 60], "flight_level": None,
        "alpha": 1.0}


def bench_plan_while_streaming(args, stream_to_fleet) -> dict:
    """The benchmark (see the module docstring); ``stream_to_fleet`` is :func:`gcs.cli.bench._stream_to_fleet`."""
    from gcs.service.planning import plan_job

    quiet = getattr(args, "json", False)
    n, seconds, rate = 10, 10.0, 20.0
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        pool.submit(plan_job, {**PLAN, "scenario": "paper", "start": [30, 40, 25], "goal": [112, 40, 30]}).result()  # the worker up and its imports done

        async def plans() -> int:
            loop, done = asyncio.get_running_loop(), 0
            try:
                while True:
                    out = await loop.run_in_executor(pool, plan_job, PLAN)
                    assert "error" not in out, out
                    done += 1
            except asyncio.CancelledError:
                return done

        alone = asyncio.run(stream_to_fleet(n, seconds, rate))
        busy = asyncio.run(stream_to_fleet(n, seconds, rate, background=plans))
    out = {"benchmark": "serve", "vehicles": n, "rate_hz": rate, "seconds": seconds,
           "alone": {k: alone[k] for k in ("jitter_p50_ms", "jitter_p99_ms", "jitter_max_ms")},
           "planning": {**{k: busy[k] for k in ("jitter_p50_ms", "jitter_p99_ms", "jitter_max_ms")},
                        "paper_x2_plans_done": busy["background"]},
           "target_p99_ms": TARGET_P99_MS}
    out["target_met"] = out["planning"]["jitter_p99_ms"] <= TARGET_P99_MS
    out["p99_planning_over_alone"] = round(out["planning"]["jitter_p99_ms"] / max(alone["jitter_p99_ms"], 1e-6), 2)
    if not quiet:
        a, b = out["alone"], out["planning"]
        print(f"{n} vehicles at {rate:g} Hz, {seconds:g} s each: jitter alone p50 {a['jitter_p50_ms']:.2f} ms, p99 "
              f"{a['jitter_p99_ms']:.2f} ms; while planning ({b['paper_x2_plans_done']} paper-x2 plans of 3.46 M cells "
              f"in a worker process) p50 {b['jitter_p50_ms']:.2f} ms, p99 {b['jitter_p99_ms']:.2f} ms "
              f"(x{out['p99_planning_over_alone']:.2f}); target p99 <= {TARGET_P99_MS:g} ms "
              f"{'met' if out['target_met'] else 'NOT met'}")
    return out
