"""``fm2gcs bench web``: does the page keep up with a large fleet? A mosquitto, ``fm2gcs serve`` with 100
simulated vehicles publishing their states at 5 Hz, and ``fm2gcs web``, all started for the run, and the page
open in a headless Chromium (Debian's ``chromium`` and ``chromium-driver``, driven by selenium) for
``--seconds``: the age of the newest state the page shows (measured in the page, each 2 s), the frames it
drew, and its JavaScript heap at the start and the end (flat, or the page leaks)."""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gcs.cli.bench_workers import _fm2gcs, _free_port, bench_broker, service_and_sim
from gcs.errors import GcsError

VEHICLES = 100
STATE_RATE_HZ = 5
TARGET_AGE_S = 1.0


def headless_chromium(profile: Path):
    """Headless Chromium driven by selenium (Debian's ``chromium`` and ``chromium-driver``), 1200 x 800, with
    its profile in ``profile``; GcsError naming what to install when something is missing."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        raise GcsError("bench web needs selenium (pip install selenium)") from None
    binary, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if binary is None or driver is None:
        raise GcsError("bench web needs Chromium: apt-get install chromium chromium-driver")
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1200,800",
                "--enable-precise-memory-info", "--js-flags=--expose-gc", f"--user-data-dir={profile}"):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(driver), options=opts)


def _heap(d) -> float | None:
    """The page's live JavaScript heap in bytes: collected first (garbage is not a leak)."""
    return d.execute_script("if (window.gc) { gc(); } return performance.memory ? performance.memory.usedJSHeapSize : null")


def _sample(d) -> dict:
    # the age of the newest position shown, now: from the service hearing it to this moment on the page
    return d.execute_script("const s = window.fm2gcsStats; return {stats: s, age: s && s.newestRx ? "
                            "Date.now() / 1000 - s.newestRx : null}")


def bench_web(args) -> dict:
    """The benchmark (see the module docstring)."""
    from selenium.webdriver.common.by import By

    quiet = getattr(args, "json", False)
    seconds = float(getattr(args, "seconds", 300.0))
    password = "bench-web-password"
    with tempfile.TemporaryDirectory() as tmp, bench_broker() as port, \
            service_and_sim(port, "bweb", VEHICLES, "--state-rate-hz", str(STATE_RATE_HZ)):
        pw = Path(tmp) / "web.pass"
        pw.write_text(password)
        web_port = _free_port()
        web = _fm2gcs("web", "--fleet", "bweb", "--listen", f"127.0.0.1:{web_port}", "--password-file", str(pw),
                      "--broker-port", str(port))
        d = None
        try:
            time.sleep(2.0)
            d = headless_chromium(Path(tmp) / "profile")
            d.get(f"http://127.0.0.1:{web_port}/")
            d.find_element(By.ID, "password").send_keys(password)
            d.find_element(By.CSS_SELECTOR, "#login-form button").click()
            end = time.monotonic() + 120
            while (_sample(d)["stats"] or {}).get("vehicles", 0) < VEHICLES:
                if time.monotonic() > end:
                    raise GcsError(f"the page never showed {VEHICLES} vehicles: {_sample(d)}")
                time.sleep(0.5)
            first, heap0 = _sample(d), _heap(d)
            ages, t0 = [], time.monotonic()
            while time.monotonic() - t0 < seconds:
                time.sleep(2.0)
                s = _sample(d)
                ages.append(s["age"])
                if not quiet and sys.stderr.isatty():
                    print(f"\r  {time.monotonic() - t0:.0f}/{seconds:.0f} s, newest state {ages[-1]:.2f} s old",
                          end="", file=sys.stderr, flush=True)
            last, heap1 = _sample(d), _heap(d)
        finally:
            if d is not None:
                d.quit()
            web.terminate()
            web.wait(timeout=15)
    a = np.array([x for x in ages if x is not None])
    out = {"benchmark": "web", "vehicles": VEHICLES, "state_rate_hz": STATE_RATE_HZ, "seconds": seconds,
           "age_s_p50": round(float(np.median(a)), 3), "age_s_max": round(float(a.max()), 3),
           "frames_per_s": round((last["stats"]["frames"] - first["stats"]["frames"]) / seconds, 1),
           "snapshots_per_s": round((last["stats"]["snapshots"] - first["stats"]["snapshots"]) / seconds, 2),
           "heap_mb_start": None if heap0 is None else round(heap0 / 2 ** 20, 1),
           "heap_mb_end": None if heap1 is None else round(heap1 / 2 ** 20, 1)}
    out["age_target_met"] = out["age_s_max"] < TARGET_AGE_S
    if not quiet:
        print(f"{VEHICLES} vehicles at {STATE_RATE_HZ} Hz for {seconds:.0f} s: the newest state the page showed was "
              f"{out['age_s_p50']:.2f} s old (median), {out['age_s_max']:.2f} s at worst (target < {TARGET_AGE_S:g} s: "
              f"{'met' if out['age_target_met'] else 'NOT met'}); {out['frames_per_s']:.0f} frames/s, "
              f"{out['snapshots_per_s']:.1f} snapshots/s; JavaScript heap after a collection {out['heap_mb_start']} MB "
              f"at the start, {out['heap_mb_end']} MB at the end")
    return out
