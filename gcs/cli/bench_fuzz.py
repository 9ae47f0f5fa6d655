"""``fm2gcs bench fuzz``: the long fuzz run. A simulated vehicle flies (armed, in the air, a ground
station streaming offboard setpoints over real UDP) while hostile frames (:mod:`gcs.protocol.fuzz`)
go into both ends' receive paths as if from the peer's address (a radio has no addresses: anyone's
frame arrives as the peer's). Printed: frames in, dropped and handled per end, errors in our handlers,
whether each end still hears the other, and the memory before and after."""

from __future__ import annotations

import asyncio
import itertools
import resource
import sys
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[2] / "tests" / "data"


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


async def _fuzz(frames: int, seed: int, quiet: bool) -> dict:
    import logging

    from gcs.protocol.fuzz import command_frames, corpus_from_messages, hostile_frames
    from gcs.vehicles import commands
    from gcs.vehicles.link import MavlinkSocket
    from gcs.vehicles.offboard import OffboardStreamer, start_offboard
    from gcs.vehicles.tlog import read_tlog
    from sim.server import DEFAULT_HOME, SimConfig, Simulator, VehiclePorts

    msgs = []
    for log in sorted(DATA.glob("*.tlog")):
        msgs += [m for _, m in itertools.islice(read_tlog(log), 5000)]
    corpus = corpus_from_messages(msgs) + command_frames() * 40
    async with MavlinkSocket("udpin://127.0.0.1:0") as sock:
        async with Simulator(SimConfig((DEFAULT_HOME,), (VehiclePorts(0, sock.local_port, None, None),),
                                       speed=4.0, preflight_s=0.2)) as sim:
            link = await sock.vehicle(1, 10.0)
            await commands.wait_ready(link, 20.0)
            await commands.arm(link)
            await commands.takeoff(link, 15.0)
            await link.wait_until(lambda t: (t.alt_rel_m or 0) > 14.0, 30.0, "at 15 m")
            vehicle = sim.vehicles[0]
            sim_link = vehicle.links["gcs"]
            gcs_addr, vehicle_addr = sim_link.remote, link.remote
            logging.getLogger("gcs").setLevel(logging.CRITICAL)  # the fuzz is loud on purpose
            logging.getLogger("sim").setLevel(logging.CRITICAL)
            rss0, t0 = _rss_mb(), time.monotonic()
            async with OffboardStreamer(rate_hz=20.0) as streamer:
                await start_offboard(streamer, link)
                for k, frame in enumerate(hostile_frames(corpus, frames, seed)):
                    sim_link._receive(frame, gcs_addr)
                    sock._datagram(frame, vehicle_addr)
                    if k % 50 == 0:
                        await asyncio.sleep(0)  # the real traffic flows between the hostile frames
                    if not quiet and sys.stderr.isatty() and k % 5000 == 0:
                        print(f"\r  {k}/{frames} frames", end="", file=sys.stderr, flush=True)
                await asyncio.sleep(2.0)
                heard = link.telemetry.age_s(link.telemetry.heartbeat_t_s, sock.now()) < 2.0
                served = sim_link.counters.rx_packets
                await asyncio.sleep(1.0)
                vehicle_hears_gcs = sim_link.counters.rx_packets > served  # the stream still arrives
            seconds = time.monotonic() - t0
            rss1 = _rss_mb()
            spam = _spam(sock, vehicle_addr)
            if not quiet and sys.stderr.isatty():
                print(file=sys.stderr)
            return {"frames": frames, "seed": seed, "seconds": round(seconds, 1),
                    "vehicle": {"bad_frames": sim_link.counters.bad_frames, "handled": sim_link.counters.rx_packets,
                                "handler_errors": sim_link.counters.handler_errors, "tick_errors": sim.tick_errors,
                                "hears_the_ground_station": vehicle_hears_gcs,
                                "mode_at_the_end": vehicle.ap.mode.name, "armed_at_the_end": vehicle.ap.armed},
                    "ground_station": {"bad_frames": sock.counters.bad_frames, "handled": sock.counters.rx_packets,
                                       "handler_errors": sock.counters.handler_errors,
                                       "impostors": sock.counters.impostors, "foreign": sock.counters.foreign,
                                       "hears_the_vehicle": heard, "texts_kept": len(link.telemetry.statustexts)},
                    "peak_rss_mb_before": round(rss0, 1), "peak_rss_mb_after": round(rss1, 1), "spam": spam}


def _spam(sock, vehicle_addr, texts: int = 200_000, ports: int = 20_000) -> dict:
    """The issue's memory cases: 200k STATUSTEXTs from the vehicle, one packet from each of 20k source
    ports; what is kept after each, and the peak memory."""
    from gcs.protocol.px4 import MAVLINK as M

    mav = M.MAVLink(None, 1, 1)
    rss0 = _rss_mb()
    for k in range(texts):
        sock._datagram(M.MAVLink_statustext_message(6, b"spam %d" % k, k % 60000 + 1, 0).pack(mav), vehicle_addr)
    rss1 = _rss_mb()
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(M.MAVLink(None, 200, 1))
    for k in range(ports):
        sock._datagram(hb, ("127.0.0.2", 1024 + k))
    rss2 = _rss_mb()
    link = sock.vehicles[1]
    return {"statustexts_sent": texts, "texts_kept": len(link.telemetry.statustexts),
            "rss_growth_mb_texts": round(rss1 - rss0, 1), "source_ports": ports,
            "parsers_kept": len(sock._parsers), "rss_growth_mb_ports": round(rss2 - rss1, 1)}


def bench_fuzz(args) -> dict:
    """``--frames`` (default 100,000) hostile frames into both ends of a flying link, then as many hostile
    bus messages to ``fm2gcs serve`` (:mod:`gcs.cli.bench_bus_fuzz`)."""
    quiet = getattr(args, "json", False)
    out = asyncio.run(_fuzz(getattr(args, "frames", 100_000), getattr(args, "seed", 0), quiet))
    ok = (out["vehicle"]["handler_errors"] == 0 and out["vehicle"]["tick_errors"] == 0
          and out["ground_station"]["handler_errors"] == 0 and out["vehicle"]["hears_the_ground_station"]
          and out["ground_station"]["hears_the_vehicle"])
    out["survived"] = ok
    from gcs.cli.bench_bus_fuzz import VEHICLES, bench_bus_fuzz

    bus = out["bus"] = bench_bus_fuzz(getattr(args, "frames", 100_000), getattr(args, "seed", 0), quiet)
    bus["survived"] = bus["service_up_after"] and bus["vehicles_listed_after"] == list(range(1, VEHICLES + 1))
    out["survived"] = ok and bus["survived"]
    if not quiet:
        v, g = out["vehicle"], out["ground_station"]
        print(f"{out['frames']} hostile frames (seed {out['seed']}) into both ends in {out['seconds']:.0f} s")
        print(f"vehicle: {v['bad_frames']} dropped as bad, {v['handled']} handled, {v['handler_errors']} handler "
              f"errors, {v['tick_errors']} tick errors; hears the ground station: {v['hears_the_ground_station']}; "
              f"ends {'armed' if v['armed_at_the_end'] else 'disarmed'} in {v['mode_at_the_end']}")
        print(f"ground station: {g['bad_frames']} dropped as bad, {g['handled']} handled, {g['handler_errors']} "
              f"handler errors, {g['impostors']} impostors; hears the vehicle: {g['hears_the_vehicle']}; "
              f"{g['texts_kept']} texts kept")
        sp = out["spam"]
        print(f"spam: {sp['statustexts_sent']} STATUSTEXTs -> {sp['texts_kept']} kept, peak memory "
              f"+{sp['rss_growth_mb_texts']:.1f} MB; {sp['source_ports']} source ports -> {sp['parsers_kept']} "
              f"parsers kept, +{sp['rss_growth_mb_ports']:.1f} MB")
        print(f"peak memory {out['peak_rss_mb_before']:.0f} MB before, {out['peak_rss_mb_after']:.0f} MB after: "
              f"{'survived' if ok else 'FAILED'}")
        c = bus["counters"]
        print(f"bus: {bus['messages']} hostile requests and other fleets' messages (seed {bus['seed']}) to fm2gcs serve "
              f"in {bus['sent_s']:.0f} s: {c.get('requests_received', 0)} requests received, "
              f"{c.get('requests_refused', 0)} refused, {c.get('requests_internal_errors', 0)} internal errors; "
              f"{bus['other_trajectories_kept']} other trajectories kept "
              f"({c.get('other_trajectories_refused_full', 0)} refused as over the bounds, "
              f"{c.get('other_trajectories_expired', 0)} over already, {c.get('bad_trajectories', 0)} malformed)")
        print(f"bus: service memory {bus['rss_before_mb']:.0f} MB before, {bus['rss_after_mb']:.0f} MB after; status "
              f"answered in {bus['status_ms_before_p50']:.1f} ms (worst {bus['status_ms_before_max']:.1f}) before, "
              f"{bus['status_ms_after_p50']:.1f} ms (worst {bus['status_ms_after_max']:.1f}) after; vehicles listed "
              f"after: {bus['vehicles_listed_after']}: {'survived' if bus['survived'] else 'FAILED'}")
    return out
