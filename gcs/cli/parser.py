"""The argument parser of ``fm2gcs``: one function per sub-command, each with examples in its ``--help``."""

from __future__ import annotations

import argparse
import math

from gcs.cli import arg_types as at
from gcs.cli import commands, sim_command

EXIT_BAD_INPUT = 2


def _triple(text: str) -> tuple[int, int, int]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected i,j,k (three integers), got {text!r}")
    try:
        return tuple(int(p) for p in parts)  # type: ignore[return-value]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected i,j,k (three integers), got {text!r}") from None


def _place(text: str) -> str:
    """``LAT,LON,HEIGHT_AGL_M`` checked as ``--goal``'s place (grid indices refused), as fly's text."""
    got = _endpoint(text)
    if isinstance(got, tuple):
        raise argparse.ArgumentTypeError(f"expected a place LAT,LON,HEIGHT_AGL_M, got grid indices {text!r}")
    return f"{got.lat_deg!r},{got.lon_deg!r},{got.height_agl_m!r}"


def _endpoint(text: str):
    """``I,J,K`` (three integers: grid indices) or ``LAT,LON,HEIGHT_AGL_M`` (with a decimal point)."""
    from gcs.maps.scenario import GeoEndpoint

    parts = text.split(",")
    if len(parts) == 3 and all(p.strip().lstrip("-").isdigit() for p in parts):
        return tuple(int(p) for p in parts)
    try:
        lat, lon, agl = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected I,J,K (grid indices) or LAT,LON,HEIGHT_AGL_M, got {text!r}") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(agl) and 0 <= agl <= 10000):
        raise argparse.ArgumentTypeError(f"expected LAT,LON,HEIGHT_AGL_M with a latitude in -90..90, a longitude in "
                                         f"-180..180 and a height of 0..10000 m above the ground, got {text!r}")
    return GeoEndpoint(lat, lon, agl)


def _latlon(text: str) -> tuple[float, float]:
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON, got {text!r}") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180):
        raise argparse.ArgumentTypeError(f"expected LAT,LON with a latitude in -90..90 and a longitude in -180..180, "
                                         f"got {text!r}")
    return lat, lon


def _size(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        vals = [at.positive(p) for p in parts]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected METRES or EAST_M,NORTH_M (positive), got {text!r}") from None
    if len(vals) not in (1, 2) or max(vals) > 100_000:
        raise argparse.ArgumentTypeError(f"expected METRES or EAST_M,NORTH_M up to 100000, got {text!r}")
    return (vals[0], vals[-1])


def _map_options(p: argparse.ArgumentParser) -> None:
    from gcs.maps.dem import MAX_VOID_PX
    from gcs.maps.scenario import MapOptions

    d = MapOptions()
    p.add_argument("--dem", default=None, type=at.in_file(8 * at.GIB, "elevation model"), metavar="FILE",
                   help="terrain from an elevation model: GeoTIFF or SRTM .hgt (plain or .zip), any CRS; start and "
                        "goal may then be LAT,LON,HEIGHT_AGL_M")
    p.add_argument("--zones", action="append", default=[], type=at.in_file(64 * at.MIB, "zones file"), metavar="FILE",
                   help="no-fly zones and fences: GeoJSON or a QGroundControl .plan geoFence (repeatable)")
    p.add_argument("--centre", type=_latlon, default=None, metavar="LAT,LON",
                   help="the DEM grid's centre (default: the middle of start and goal)")
    p.add_argument("--size-m", type=_size, default=None, metavar="M[,M]",
                   help="the DEM grid's extent east,north (default: start and goal plus --margin-m)")
    p.add_argument("--margin-m", type=at.non_negative, default=d.margin_m,
                   help=f"around start and goal (default {d.margin_m:g})")
    p.add_argument("--headroom-m", type=at.positive, default=d.headroom_m,
                   help=f"the grid's height above the highest ground (default {d.headroom_m:g})")
    p.add_argument("--zone-clearance-m", type=at.non_negative, default=d.clearance_m,
                   help=f"keep this far from every zone (default {d.clearance_m:g})")
    p.add_argument("--max-void-px", type=at.int_in(0, 10**6, "a number of posts"), default=MAX_VOID_PX,
                   help=f"fill DEM voids up to this many posts from their neighbours, refuse larger (default {MAX_VOID_PX})")


def _add_fm2_options(p: argparse.ArgumentParser) -> None:
    from planner.fm2 import DEFAULT_SATURATION_M, FlightLevel

    d = FlightLevel(7)
    p.add_argument("--flight-level", type=at.count, default=None, metavar="CELLS", help="Algorithm 1: hold CELLS above ground")
    p.add_argument("--p1", type=at.exponent, default=d.p1, help=f"exponent of the level cells (default {d.p1})")
    p.add_argument("--p2", type=at.exponent, default=d.p2, help=f"exponent of the other cells (default {d.p2})")
    p.add_argument("--band", type=at.int_in(0, 1000, "a number of cells"), default=d.band_cells, help=f"level band half-width in cells (default {d.band_cells})")
    p.add_argument("--w-max", type=at.positive, default=d.w_max, help=f"headroom: W scaled into [0, w_max] (default {d.w_max})")
    p.add_argument("--paper-literal", action="store_true", help="Algorithm 1 exactly as printed: p1=1, p2=0.5, one layer, no headroom")
    p.add_argument("--alpha", type=at.exponent, default=1.0, help="adjustment exponent of W (default 1)")
    p.add_argument("--saturation-m", type=at.non_negative, default=DEFAULT_SATURATION_M,
                   help=f"distance beyond which the speed is full (default {DEFAULT_SATURATION_M:g} m; 0 for none)")


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _latlonalt(text: str):
    from gcs.protocol.geo import MAX_ALT_AMSL_M, MIN_ALT_AMSL_M, GeoPoint

    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT_AMSL_M, got {text!r}") from None
    if not GeoPoint(lat, lon, alt).is_on_earth():
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT_AMSL_M with a latitude in -90..90, a longitude in "
                                         f"-180..180 and an altitude of {MIN_ALT_AMSL_M:g}..{MAX_ALT_AMSL_M:g} m, "
                                         f"got {text!r}")
    return GeoPoint(lat, lon, alt)


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Examples kept as written; every option's default shown, unless its help says it already or it has
    none (None, False, an empty list)."""

    def _get_help_string(self, action) -> str:
        text = action.help or ""
        default = action.default
        if "default" in text or default in (None, False, [], argparse.SUPPRESS) or not action.option_strings:
            return text
        return f"{text} (default %(default)s)" if text else "(default %(default)s)"


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def _sub(sub, name: str, help_text: str, func, *examples: str) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help_text, description=help_text, epilog=_examples(*examples) if examples else None,
                       formatter_class=_HelpFormatter)
    p.set_defaults(func=func)
    return p


def _terrain_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grid", default=None, type=at.in_file(4 * at.GIB, "grid"), metavar="FILE.npz", help="terrain: a grid.npz written by fm2gcs plan")
    p.add_argument("--heightmap", default=None, type=at.in_file(4 * at.GIB, "heightmap"), metavar="FILE.npy", help="terrain: ground heights in metres, float (nx, ny)")
    p.add_argument("--cell-m", type=at.positive, default=None, help="cell size for --heightmap or --dem (default 15)")
    p.add_argument("--nz", type=at.count, default=None, help="layers for --heightmap")


def _add_plan(sub) -> None:
    p = _sub(sub, "plan", "plan an FM² path and write path, metrics, grid and figures", commands.cmd_plan,
             "fm2gcs plan --scenario paper --flight-level 7 --out runs/plan",
             "fm2gcs plan --heightmap hills.npy --cell-m 10 --nz 40 --start 5,5,12 --goal 90,60,15 --out runs/hills",
             "fm2gcs plan --dem zurich.tif --zones nofly.geojson --start 47.3977,8.5456,40 --goal 47.3990,8.5700,40 "
             "--shape triangle:30,60 --flight-level 3 --out runs/zurich")
    p.add_argument("--scenario", default="paper", help="built-in scenario: paper or paper-x2")
    p.add_argument("--start", type=_endpoint, default=None, metavar="I,J,K|LAT,LON,AGL")
    p.add_argument("--goal", type=_endpoint, default=None, metavar="I,J,K|LAT,LON,AGL")
    p.add_argument("--shape", default=None, metavar="SPEC", help="plan a formation of this shape (with --dem)")
    _terrain_options(p)
    _map_options(p)
    p.add_argument("--out", required=True, type=at.out_dir, metavar="DIR")
    _add_fm2_options(p)


def _add_sim(sub) -> None:
    s = _sub(sub, "sim", "run PX4-like simulated vehicles on PX4 SITL's UDP ports", sim_command.cmd_sim,
             "fm2gcs sim --vehicles 3 --speed 4",
             "fm2gcs sim --vehicles 2 --home 47.397742,8.545594,488 --spacing 20 --fault 1:gcs:loss=0.2",
             "fm2gcs sim --vehicles 3 --home 47.397742,8.545594,0 --spacing 20 --dem zurich.tif",
             "fm2gcs sim --vehicles 100 --per-row 10 --spacing 5 --speed 4")
    s.add_argument("--vehicles", type=at.int_in(1, 255, "a number of vehicles"), default=1)
    s.add_argument("--home", type=_latlonalt, default=None, metavar="LAT,LON,ALT", help="first vehicle's home (AMSL)")
    s.add_argument("--dem", default=None, type=at.in_file(8 * at.GIB, "elevation model"), metavar="FILE",
                   help="the world's ground from an elevation model; each home's altitude is the ground there")
    s.add_argument("--spacing", type=at.non_negative, default=5.0, metavar="M", help="homes this far apart, eastward")
    s.add_argument("--per-row", type=at.int_in(1, 255, "a number of vehicles"), default=None, metavar="N",
                   help="homes in rows of N (a field), each row --spacing south of the one before (default: one line)")
    s.add_argument("--speed", type=at.float_in(0.1, 50.0, "a time scale"), default=1.0,
                   help="simulated seconds per wall second (0.1 to 50)")
    s.add_argument("--preflight-s", type=at.non_negative, default=3.0, help="seconds before pre-arm checks pass")
    s.add_argument("--battery-s", type=at.positive, default=1500.0, metavar="S",
                   help="seconds of hover on a full battery (a hundred vehicles' spread-out and flight take longer "
                        "than one's; match fly's --endurance-s)")
    s.add_argument("--gcs-port-base", type=at.port, default=None,
                   help="GCS link listen port of vehicle 0, the next ones counting up (default 18570, PX4 SITL's; 0: "
                        "each a free port the OS chooses, printed)")
    s.add_argument("--gcs-remote", type=at.port, default=0, help="GCS link destination port (default 14550)")
    s.add_argument("--api-port-base", type=at.port, default=None,
                   help="API link listen port of vehicle 0 (default 14580; 0: free ports the OS chooses, printed)")
    s.add_argument("--api-remote-base", type=at.port, default=0, help="API link destination port of vehicle 0 (default 14540)")
    s.add_argument("--no-api-link", action="store_true",
                   help="no API link (PX4 SITL's second one, for MAVSDK): a ground station alone needs only the GCS "
                        "link, and the API link's streams are most of a simulator's CPU")
    s.add_argument("--fault", action="append", metavar="I:LINK:k=v,...", help="inject faults, e.g. 0:gcs:loss=0.2,delay_s=0.1")
    _signing_option(s, "every vehicle holds this key from boot (as PX4 with a key on its SD card)")
    s.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="set a parameter on every vehicle at boot, e.g. COM_OBL_RC_ACT=5 (hold on offboard loss)")


def _add_replay(sub) -> None:
    r = _sub(sub, "replay", "summary and plots (track, altitude, modes) of a .tlog", commands.cmd_replay,
             "fm2gcs replay runs/demo/flight.tlog --out runs/demo/replay")
    r.add_argument("file", type=at.in_file(16 * at.GIB, "telemetry log"), metavar="FILE.tlog")
    r.add_argument("--out", default=None, type=at.out_dir, metavar="DIR", help="where the PNGs go (default: beside the log)")


def _add_demo(sub) -> None:
    dm = _sub(sub, "demo", "the main job: plan Case 2 and fly it on 3 simulated vehicles, with a report",
              commands.cmd_demo, "fm2gcs demo", "fm2gcs demo --goal 48,40,26 --speed 10 --out runs/short")
    dm.add_argument("--out", default="runs/demo", type=at.out_dir, metavar="DIR",
                    help="the run folder: plan, log, tlog, report, plots")
    dm.add_argument("--speed", type=at.positive, default=12.0, help="simulator speed-up (default 12x)")
    dm.add_argument("--goal", type=_triple, default=None, metavar="I,J,K", help="a nearer goal for a shorter flight")


def _add_fly(sub) -> None:
    from gcs.files.shape_spec import SHAPE_HELP
    from gcs.flight.options import LOST_LINK_WAIT_S

    fl = _sub(sub, "fly", "fly a planned formation on MAVLink vehicles (simulator or PX4 SITL)", commands.cmd_fly,
              "fm2gcs fly --connect udpin://0.0.0.0:14550                      # PX4 SITL instances, plan at the leader",
              "fm2gcs fly --connect udpin://0.0.0.0:14550 --mode mission --goal 48,40,26",
              "fm2gcs fly --connect udpin://0.0.0.0:14550 --origin 47.38,8.52,0 # the grid corner placed by hand",
              "fm2gcs fly --connect udpin://0.0.0.0:14550 --events rehearsal.json --on-lost reform  # replan in flight")
    fl.add_argument("--connect", action="append", required=True, metavar="URL",
                    help="connection string; repeat per socket (udpin://0.0.0.0:14550 hears every SITL instance)")
    fl.add_argument("--case", choices=["case1", "case2"], default="case2",
                    help="on the paper's terrain: case2 holds the flight level 7, case1 none")
    _terrain_options(fl)
    fl.add_argument("--flight-level", type=at.int_in(1, 1000, "a number of cells"), default=None, metavar="CELLS",
                    help="hold CELLS above the ground (1 to 1000; the grid must have room for it)")
    fl.add_argument("--hold-level-gain", type=at.non_negative, default=0.0, metavar="G",
                    help="slow the formation while a vehicle is off its level (0: the paper's constant speed; "
                         "Case 2 uses 16: `fm2gcs reproduce case2` prints how well it holds the level and how much slower)")
    fl.add_argument("--shape", default="triangle", metavar="SPEC", help=f"the formation: {SHAPE_HELP}")
    fl.add_argument("--start", type=_endpoint, default=None, metavar="I,J,K|LAT,LON,AGL",
                    help="the leader's start (default the paper's)")
    fl.add_argument("--goal", type=_endpoint, default=None, metavar="I,J,K|LAT,LON,AGL",
                    help="the leader's goal (default the paper's)")
    _map_options(fl)
    fl.add_argument("--origin", type=_latlonalt, default=None, metavar="LAT,LON,ALT",
                    help="where the grid's corner cell (0,0,0) is; default: the plan anchored at the vehicles "
                         "(the leader's start over its home, the ground there at the home's altitude)")
    fl.add_argument("--anchor", type=at.sysid, default=None, metavar="SYSID",
                    help="anchor the plan at this vehicle's home instead of the leader's (system id)")
    fl.add_argument("--max-distance-m", type=at.positive, default=1000.0, metavar="M",
                    help="refuse a plan whose start is farther than M metres from a vehicle (default 1000)")
    fl.add_argument("--tracking-bound-cells", type=at.positive, default=3.0, metavar="CELLS",
                    help="abort when a vehicle is farther than CELLS cells of the plan's grid off its trajectory "
                         "(default 3)")
    fl.add_argument("--endurance-s", type=at.positive, default=1200.0, metavar="S",
                    help="flight time on a full battery; the preflight wants the plan's time plus 25 %% reserve "
                         "(default 1200)")
    fl.add_argument("--mode", choices=["offboard", "mission"], default="offboard",
                    help="offboard: setpoints streamed from here; mission: each vehicle flies an uploaded mission")
    fl.add_argument("--rate", type=at.float_in(1.0, 500.0, "a setpoint rate in Hz"), default=20.0,
                    help="setpoint rate in Hz (offboard; 1 to 500)")
    fl.add_argument("--speed", type=at.float_in(0.1, 50.0, "a time scale"), default=1.0,
                    help="the vehicles' time scale (SITL speed factor; 0.1 to 50)")
    fl.add_argument("--on-abort", choices=["land", "return"], default="land",
                    help="what every vehicle does after holding when the flight is aborted")
    fl.add_argument("--lost-link-wait-s", type=at.positive, default=LOST_LINK_WAIT_S, metavar="S",
                    help="a vehicle whose link is lost is still commanded down, with back-off, for S seconds "
                         f"(of the vehicles' time), waiting to hear it again (default {LOST_LINK_WAIT_S:g})")
    fl.add_argument("--events", default=None, type=at.in_file(4 * at.MIB, "events file"), metavar="FILE.json",
                    help="timed events (a no-fly zone appears, a new goal) that replan the formation in flight")
    fl.add_argument("--on-lost", choices=["abort", "reform"], default="abort",
                    help="a follower lost (link, offboard, battery): everyone holds and lands (abort), or the "
                         "others re-form without it and fly on (reform)")
    fl.add_argument("--out", default="runs/fly", type=at.out_dir, metavar="DIR",
                    help="the run folder: log, tlog, summary, plots")
    _signing_option(fl)


def _add_reproduce(sub) -> None:
    rp = _sub(sub, "reproduce", "the paper's formation cases: figures 8-11 and Table 1, both engines",
              commands.cmd_reproduce, "fm2gcs reproduce case2 --out runs/case2")
    rp.add_argument("case", choices=["case1", "case2"])
    rp.add_argument("--out", required=True, type=at.out_dir, metavar="DIR")


def _add_vehicle_commands(sub) -> None:
    st = _sub(sub, "status", "live one-screen view of a vehicle", commands.cmd_status,
              "fm2gcs status udpin://0.0.0.0:14550 --sysid 2", "fm2gcs status udpout://127.0.0.1:18570 --duration 10")
    st.add_argument("url", help="connection: udpin://0.0.0.0:14550 (listen) or udpout://127.0.0.1:18570 (send to)")
    st.add_argument("--sysid", type=at.sysid, default=None, help="which vehicle (default: the first heard)")
    st.add_argument("--connect-timeout", type=at.positive, default=10.0, metavar="S", help="wait S seconds for a heartbeat")
    st.add_argument("--duration", type=at.positive, default=None, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    m = _sub(sub, "mission", "upload or download a QGroundControl .plan (mission, fence, rally)", commands.cmd_mission,
             "fm2gcs mission upload survey.plan --to udpin://0.0.0.0:14550",
             "fm2gcs mission download back.plan --from udpin://0.0.0.0:14550 --sysid 1")
    msub = m.add_subparsers(dest="action", required=True, parser_class=_OneLineParser)
    up = msub.add_parser("upload", help="upload FILE.plan, each part verified by a download")
    up.add_argument("file", type=at.in_file(16 * at.MIB, "plan"), metavar="FILE.plan")
    up.add_argument("--to", required=True, metavar="URL")
    down = msub.add_parser("download", help="download a vehicle's plan into FILE.plan")
    down.add_argument("file", type=at.out_file, metavar="FILE.plan")
    down.add_argument("--from", required=True, metavar="URL")
    for q in (up, down):
        q.add_argument("--sysid", type=at.sysid, default=None, help="which vehicle (default: the first heard)")
        q.add_argument("--connect-timeout", type=at.positive, default=10.0, metavar="S", help="wait S seconds for a heartbeat")
        _signing_option(q)
    _signing_option(st)
    sg = _sub(sub, "signing", "give a vehicle a MAVLink 2 signing key (SETUP_SIGNING), over a link you trust",
              commands.cmd_signing, "fm2gcs signing setup --to udpin://0.0.0.0:14550 --key-file fleet.key",
              "FM2GCS_SIGNING_KEY=$(cat old.key) fm2gcs signing setup --to udpout://127.0.0.1:18570 --key-file new.key")
    sg.add_argument("action", choices=["setup"])
    sg.add_argument("--to", required=True, metavar="URL")
    sg.add_argument("--key-file", required=True, type=at.in_file(4 * at.KIB, "signing key"), metavar="FILE", help="the new key: 32 bytes or 64 hex digits")
    sg.add_argument("--sysid", type=at.sysid, default=None, help="which vehicle (default: the first heard)")
    sg.add_argument("--connect-timeout", type=at.positive, default=10.0, metavar="S", help="wait S seconds for a heartbeat")
    _signing_option(sg, "the vehicle's current key, when it has one")


def _signing_option(p, what: str = "sign every packet and hear only packets signed with this key") -> None:
    p.add_argument("--signing-key-file", default=None, type=at.in_file(4 * at.KIB, "signing key"), metavar="FILE",
                   help=f"MAVLink 2 signing: {what}; 32 bytes or 64 hex digits in FILE (default $FM2GCS_SIGNING_KEY; "
                        "never on the command line)")


#: What each benchmark measures, in a line.
BENCH_HELP = {
    "swarm": "4 to 100 vehicles: per-cycle plan time, spread-out, landing, setpoint jitter and GCS CPU",
    "fleet-flight": "a whole flight of 100 (--vehicles) simulated vehicles by fly: phases, tracking, separation, "
                    "the tlog's end states, the station's CPU and memory",
    "transfer": "spread-out and landing times for 3, 10 and 30 vehicles at three layouts",
    "serve": "setpoint jitter to 10 vehicles while the service plans",
    "workers": "plans per minute with 1 and 2 planning workers on the bus",
    "mqtt": "50 and 200 vehicles through the service and mosquitto: latency, rate, CPU",
    "planner": "plan time and memory on the paper grid and a 9.6 M-cell DEM grid, engines side by side",
    "sim": "the simulator with 1 to 100 vehicles: tick rate, CPU, packets",
    "link": "setpoint jitter to 10 and 50 vehicles; verified uploads over a clean and a lossy link",
    "formation": "per-cycle time (and per vehicle) of the formation with 2 to 99 followers, both engines",
    "fuzz": "hostile frames into a flying link, then hostile bus messages to the service",
    "replan": "time from a replanning event to the first new setpoint",
    "web": "100 vehicles at 5 Hz on the page in a headless Chromium: the age of what it shows, its memory",
}


def _add_bench(sub) -> None:
    from gcs.cli import bench

    b = _sub(sub, "bench", "benchmarks that print ratios measured side by side", commands.cmd_bench,
             "fm2gcs bench planner", "fm2gcs bench formation --json", "fm2gcs bench fuzz --frames 20000 --seed 1")
    benches = b.add_subparsers(dest="what", required=True, parser_class=_OneLineParser, metavar="BENCH")
    own = {}  # each bench takes its own options only
    for name in sorted(bench.BENCHES):
        own[name] = benches.add_parser(name, help=BENCH_HELP[name], description=BENCH_HELP[name],
                                       formatter_class=_HelpFormatter)
        own[name].add_argument("--json", action="store_true", help="print one JSON object (logs go to stderr)")
    own["planner"].add_argument("--repeat", type=at.int_in(1, 100, "a number of runs"), default=3,
                                help="runs per measure; the best is kept")
    own["planner"].add_argument("--dem", default=None, type=at.in_file(8 * at.GIB, "elevation model"), metavar="FILE",
                                help="the DEM of the 9.6 M-cell grid (default tests/data/zurich_srtm_1arcsec.tif)")
    own["fuzz"].add_argument("--frames", type=at.count, default=100_000,
                             help="hostile frames into a link, and as many bus messages to the service")
    for name in ("fuzz", "replan"):
        own[name].add_argument("--seed", type=at.int_in(0, 2**31, "a seed"), default=0, help="the random inputs' seed")
    own["replan"].add_argument("--vehicles", type=at.int_in(2, 100, "a number of vehicles"), default=None,
                               help="also N vehicles in a block over flat ground (as bench swarm's), 15 events")
    ff = own["fleet-flight"]
    ff.add_argument("--vehicles", type=at.int_in(2, 100, "a number of vehicles"), default=100,
                    help="vehicles in the simulator (homes in rows of ten, 5 m apart) and the block")
    ff.add_argument("--speed", type=at.float_in(0.5, 20, "a time scale"), default=2.0,
                    help="the simulator's and the station's time scale (a hundred keep 2x on two cores)")
    ff.add_argument("--goal", type=_place, default="47.4067,8.5456,40", metavar="LAT,LON,AGL",
                    help="fly's --goal (default a kilometre north of the simulator's home, 40 m up)")
    ff.add_argument("--out", type=at.out_dir, default=None, metavar="DIR", help="the run folder (default a new temporary one)")
    own["web"].add_argument("--seconds", type=at.float_in(10, 3600, "a number of seconds"), default=300.0,
                            help="how long the page is watched")
    own["link"].add_argument("--uploads", type=at.int_in(1, 10000, "a number of uploads"), default=50,
                             help="verified mission uploads per link")


def _broker_login(p) -> None:
    p.add_argument("--broker-host", default=None, metavar="HOST", help="the MQTT broker (default 127.0.0.1)")
    p.add_argument("--broker-port", type=at.port, default=None, metavar="PORT", help="its port (default 1883)")
    p.add_argument("--broker-username", default=None, metavar="NAME")
    p.add_argument("--broker-password-file", default=None, type=at.in_file(4 * at.KIB, "password file"), metavar="FILE", help="the password, never on the command line")
    p.add_argument("--broker-tls-ca-file", default=None, type=at.in_file(1 * at.MIB, "CA file"), metavar="FILE", help="TLS to the broker, trusting this CA")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("fm2gcs")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "(not installed)"


def _add_serve(sub) -> None:
    from gcs.cli.serve_command import add_serve

    add_serve(sub, _sub, _broker_login)


def _add_web(sub) -> None:
    from gcs.cli.web_command import add_web

    add_web(sub, _sub, _broker_login, at.in_file, at.float_in)


#: Each sub-command's name and what adds it (``_add_vehicle_commands`` adds three, ``_add_serve`` two).
COMMANDS = {"plan": _add_plan, "sim": _add_sim, "replay": _add_replay, "demo": _add_demo, "fly": _add_fly,
            "reproduce": _add_reproduce, "status": _add_vehicle_commands, "mission": _add_vehicle_commands,
            "signing": _add_vehicle_commands, "bench": _add_bench, "serve": _add_serve, "worker": _add_serve,
            "web": _add_web}


def _command_in(argv) -> str | None:
    """The sub-command ``argv`` names (its first word that is not an option), or None."""
    for word in argv or ():
        if not word.startswith("-"):
            return word
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser of every sub-command; given the command line ``argv``, of the sub-command it
    names only, when it names one (the others' options import what their defaults come from: the maps'
    rasterio and scipy cost a simulator's process 0.8 s of CPU at every start)."""
    ap = _OneLineParser(prog="fm2gcs", description="FM² formation planning and a PX4 ground station.",
                        epilog=_examples("fm2gcs demo", "fm2gcs fly --connect udpin://0.0.0.0:14550", "fm2gcs fly --help"),
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"fm2gcs {_version()}")
    ap.add_argument("-v", "--verbose", action="count", default=0, help="more detail (debug, with logger names)")
    ap.add_argument("-q", "--quiet", action="count", default=0, help="only warnings and errors")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)
    named = COMMANDS.get(_command_in(argv))
    for add in dict.fromkeys(COMMANDS.values()) if named is None else (named,):
        add(sub)
    return ap
