"""``fm2gcs bench fleet-flight``: a whole flight of N simulated vehicles from one ground station, as a user runs it.

``fm2gcs sim --vehicles N --per-row 10 --spacing 5`` (homes on a field 5 m apart, in its own process, GCS link
only; PX4's offboard loss timeout COM_OF_LOSS_T one second of wall time, as a real link at 1x: its 1 s of
the vehicles' time would be 1/X s at X times, less than any ground station's link gives) and ``fm2gcs fly
--goal ... --shape block:N-1,60 --flight-level 3 --rate 20`` against it (its own process): the plan, the
preflight (the spread-out searched from the homes), the take-off, the hover until the spread-out begins, the
spread-out and the formation at 20 Hz setpoints to every vehicle, the landing; then the run folder's report
and the tlog read back (every vehicle's last heartbeat and landed state). Prints the phases' wall and vehicle
seconds, the tracking and the separation, how many vehicles the tlog leaves disarmed on the ground, and the
station's CPU and peak memory.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Lines of ``fm2gcs fly`` whose wall times the phases are measured between (the first line holding each).
MARKS = {"planned": "planned ", "preflight": "preflight passed", "take_off": "arming and taking off",
         "streaming": "streaming, switching to offboard", "landing": "landing at the goal"}


#: How long a Ctrl-C'd ``fly`` is given to bring every vehicle down before the simulator stops.
FLY_END_S = 600.0


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "gcs.cli.main", *args]


def fly_fleet(n: int, speed: float, goal: str, out: Path, say=print) -> dict:
    """Fly ``n`` vehicles (see the module) into run folder ``out``; the measures as a dict."""
    port = _free_udp_port()
    sim = subprocess.Popen(_cli("sim", "--vehicles", str(n), "--per-row", "10", "--spacing", "5", "--speed", f"{speed:g}",
                                "--battery-s", "3000", "--gcs-port-base", "0", "--gcs-remote", str(port), "--no-api-link",
                                "--param", f"COM_OF_LOSS_T={speed:g}"),
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # a pipe never read would fill
    try:
        t0 = time.monotonic()
        fly = subprocess.Popen(_cli("fly", "--connect", f"udpin://127.0.0.1:{port}", "--speed", f"{speed:g}", "--goal",
                                    goal, "--shape", f"block:{n - 1},60", "--flight-level", "3", "--size-m", "2400,3000",
                                    "--rate", "20", "--endurance-s", "3000", "--out", str(out)),
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        at: dict[str, float] = {}
        lines: list[str] = []
        try:
            for line in fly.stdout:
                lines.append(line.rstrip())
                for key, words in MARKS.items():
                    if key not in at and words in line:
                        at[key] = time.monotonic() - t0
                        say(f"  {at[key]:7.1f} s  {line.strip()[:120]}")
        except KeyboardInterrupt:  # fly had the Ctrl-C too: it brings the vehicles down, the simulator stays for it
            fly.wait(FLY_END_S)
            raise
        _, status, usage = os.wait4(fly.pid, 0)
        fly.returncode = os.waitstatus_to_exitcode(status)
        wall_s = time.monotonic() - t0
    finally:
        sim.terminate()
        sim.wait(30)
    row = {"vehicles": n, "speed": speed, "fly_exit": fly.returncode, "wall_s": round(wall_s, 1),
           "station_cpu_s": round(usage.ru_utime + usage.ru_stime, 1),
           "station_cpu_share_of_one_core": round((usage.ru_utime + usage.ru_stime) / wall_s, 2),
           "station_peak_rss_mb": round(usage.ru_maxrss / 1024)}
    text = "\n".join(lines)
    if m := re.search(r"planned (\d+) cycles, (\d+) s of flight, in ([\d.]+) s", text):
        row |= {"cycles": int(m[1]), "formation_s": float(m[2]), "plan_s": float(m[3])}
    if m := re.search(r"spreading out to the starts \((\d+) s", text):
        row["spread_out_s"] = float(m[1])
    for a, b, name in (("planned", "preflight", "preflight_wall_s"), ("take_off", "streaming", "hover_wall_s"),
                       ("streaming", "landing", "spread_and_formation_wall_s")):
        if a in at and b in at:
            row[name] = round(at[b] - at[a], 1)
    row["reused_preflight_spread_out"] = "flying its legs" in (out / "run.log").read_text() if (out / "run.log").exists() else False
    summary = out / "summary.json"
    if summary.exists():
        s = json.loads(summary.read_text())
        row |= {k: s[k] for k in ("aborted", "all_landed_disarmed")}
        row |= {k: None if s[k] is None else round(s[k], 1) for k in ("max_tracking_error_m", "min_separation_m")}
    else:
        row["aborted"] = "no report: " + " | ".join(lines[-3:])
    if (out / "flight.tlog").exists():
        row["tlog_disarmed_on_the_ground"] = _down_in_tlog(out / "flight.tlog")
    return row


def _down_in_tlog(path: Path) -> int:
    """How many vehicles the tlog leaves disarmed on the ground (their last heartbeat and landed state)."""
    from gcs.report.replay_report import end_state
    from gcs.vehicles.telemetry import FleetTelemetry
    from gcs.vehicles.tlog import read_tlog

    fleet = FleetTelemetry()
    for t, msg in read_tlog(path):
        fleet.update(msg, t)
    return sum(end_state(v) == "disarmed, on the ground" for v in fleet.vehicles.values())


def bench_fleet_flight(args) -> dict:
    """The bench (see the module)."""
    quiet = getattr(args, "json", False)
    say = (lambda s: print(s, file=sys.stderr)) if quiet else print
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="fleet-flight-"))
    say(f"{args.vehicles} vehicles at {args.speed:g}x to {args.goal}, run folder {out}")
    row = fly_fleet(args.vehicles, args.speed, args.goal, out, say)
    row["run_folder"] = str(out)
    if not quiet and row["fly_exit"] != 0:
        print(f"fly exited {row['fly_exit']}: {row.get('aborted')}", flush=True)
    if not quiet:
        print(f"{row['vehicles']} vehicles: fly exited {row['fly_exit']}; planned {row.get('cycles')} cycles in "
              f"{row.get('plan_s')} s; preflight {row.get('preflight_wall_s')} s; take-off to the spread-out "
              f"{row.get('hover_wall_s')} s of wall time (the preflight's spread-out flown: "
              f"{row['reused_preflight_spread_out']}); spread-out {row.get('spread_out_s')} s and formation "
              f"{row.get('formation_s')} s of the vehicles' time; worst tracking {row.get('max_tracking_error_m')} m, "
              f"least separation {row.get('min_separation_m')} m; every vehicle landed and disarmed (the report): "
              f"{row.get('all_landed_disarmed')}; the tlog leaves {row.get('tlog_disarmed_on_the_ground')} of "
              f"{row['vehicles']} disarmed on the ground; the station {row['station_cpu_share_of_one_core'] * 100:.0f} % "
              f"of one core ({row['station_cpu_s']} s of CPU in {row['wall_s']} s), {row['station_peak_rss_mb']} MB at "
              f"its peak", flush=True)
    return row
