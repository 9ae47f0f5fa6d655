"""The sub-commands of ``fm2gcs``: each one reads its parsed arguments and makes one call into the library."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path as FsPath

from gcs.cli import arg_types as at
from gcs.errors import GcsError

EXIT_INTERRUPTED = 130

logger = logging.getLogger(__name__)

def _fm2_params(a: argparse.Namespace):
    from planner.fm2 import FlightLevel, FM2Params

    level = None
    if a.flight_level is not None:
        level = FlightLevel.paper_literal(a.flight_level) if a.paper_literal else FlightLevel(a.flight_level, a.p1, a.p2, a.band, a.w_max)
    if a.saturation_m is not None and a.saturation_m == 0:
        sat = None
    else:
        sat = a.saturation_m
    return FM2Params(alpha=a.alpha, saturation_m=sat, flight_level=level)


def _check_without_dem(a: argparse.Namespace) -> None:
    """Refuse the options that do nothing without ``--dem`` (or without ``--heightmap``), and two terrains
    at once: an option given and silently ignored is a flight the user did not ask for."""
    from gcs.maps.scenario import GeoEndpoint

    for name in ("start", "goal"):
        if isinstance(getattr(a, name), GeoEndpoint):
            raise GcsError(f"--{name} as LAT,LON,HEIGHT_AGL_M needs --dem (a grid without one has no place on Earth)")
    if a.zones:
        raise GcsError("--zones needs --dem (zones are placed on the DEM's ground)")
    for name in ("centre", "size_m"):
        if getattr(a, name) is not None:
            raise GcsError(f"--{name.replace('_', '-')} places the DEM's grid: it needs --dem")
    if a.grid and a.heightmap:
        raise GcsError("give one terrain: --grid or --heightmap, not both")
    if not a.heightmap:
        if a.nz is not None:
            raise GcsError("--nz sizes a --heightmap's grid: without --heightmap it would do nothing")
        if a.cell_m is not None:
            raise GcsError("--cell-m sizes the cells of a --heightmap or a --dem: without either it would do nothing")


def _map_scenario(a: argparse.Namespace, flat_ground_amsl_m: float | None = None):
    """The DEM scenario of ``--dem`` and its options (no ``--dem``: flat ground at ``flat_ground_amsl_m``)."""
    from gcs.maps.scenario import MapOptions, map_scenario

    if a.start is None or a.goal is None:
        raise GcsError("--dem needs --start and --goal (LAT,LON,HEIGHT_AGL_M or I,J,K)")
    if a.nz is not None:
        raise GcsError("--nz sizes a --heightmap's grid: a --dem's layers follow its ground and --headroom-m")
    if (a.centre is None or a.size_m is None) and not all(hasattr(p, "lat_deg") for p in (a.start, a.goal)):
        raise GcsError("grid indices on a DEM need --centre and --size-m (the grid they index)")
    cell_m = a.cell_m or MapOptions.cell_m
    # the grid holds the flight level's band and the endpoints' heights, whatever --headroom-m says
    heights = [p.height_agl_m for p in (a.start, a.goal) if hasattr(p, "height_agl_m")]
    need_m = max(((a.flight_level or 0) + 4) * cell_m, max(heights, default=0.0) + 3 * cell_m)
    opts = MapOptions(cell_m=cell_m, headroom_m=max(a.headroom_m, need_m), centre=a.centre, size_m=a.size_m,
                      margin_m=a.margin_m, clearance_m=a.zone_clearance_m, max_void_px=a.max_void_px)
    return map_scenario(a.dem, a.start, a.goal, opts, a.zones, progress=print, flat_ground_amsl_m=flat_ground_amsl_m)


def _plan_on_map(a: argparse.Namespace, params) -> int:
    from gcs.files.shape_spec import parse_shape
    from gcs.report.map_report import run_map_plan_job
    from planner.formation import FormationParams

    ms = _map_scenario(a)
    formation = None
    if a.shape:
        formation = FormationParams(parse_shape(a.shape, ms.zoned.grid.cell_m), fm2=params)
    res = run_map_plan_job(ms, params, FsPath(a.out), formation, progress=print)
    m = res.metrics
    print(f"leader path {m.length_m:.0f} m, least clearance {m.min_clearance_m:.1f} m; zones entered: "
          f"{sum(res.zone_hits.values())} points")
    print(f"wrote {len(res.files)} files to {a.out} (path.csv in indices, ENU and WGS84; plan.kml, plan.geojson, "
          f"*.plan; map.png, profile.png)")
    return 0


def cmd_plan(a: argparse.Namespace) -> int:
    """``fm2gcs plan``."""
    from gcs.report.plan_report import run_plan_job, scenario_by_name

    from gcs.report.plan_report import scenario_from_files

    params = _fm2_params(a)
    params.validate()
    if a.dem:
        if a.grid or a.heightmap:
            raise GcsError("give one terrain: --dem, --grid or --heightmap")
        return _plan_on_map(a, params)
    _check_without_dem(a)
    if a.shape:
        raise GcsError("--shape plans a formation over a --dem; fm2gcs reproduce flies the paper's")
    if a.grid or a.heightmap:
        scenario = scenario_from_files(a.grid, a.heightmap, a.cell_m, a.nz, a.start, a.goal)
    else:
        scenario = scenario_by_name(a.scenario)
    res = run_plan_job(scenario, params, FsPath(a.out), a.start, a.goal)
    m = res.metrics
    print(f"path {m.length_m:.0f} m, {m.points} points; least clearance {m.min_clearance_m:.1f} m; "
          f"largest turn {m.max_turn_rad_per_m * 1000:.1f} mrad/m")
    if m.level:
        lv = m.level
        print(f"flight level {lv.level_cells}: mean {lv.mean_cells:.2f} cells above ground, worst {lv.worst_cells:.2f} cells off, "
              f"{lv.share_within_1 * 100:.0f}% within +-1 cell (transitions excluded; {lv.share_within_1_whole * 100:.0f}% of the whole path)")
    print(f"wrote {len(res.files)} files to {a.out}")
    return 0


def cmd_bench(a: argparse.Namespace) -> int:
    """``fm2gcs bench``."""
    from gcs.cli import bench

    runner = bench.BENCHES[a.what]
    result = runner(a)
    if a.json:
        print(json.dumps(result, indent=2))
    return 0


def cmd_replay(a: argparse.Namespace) -> int:
    """``fm2gcs replay``: summary and PNG plots of a tlog."""
    from gcs.report.replay_report import write_replay_report

    out = FsPath(a.out) if a.out else FsPath(a.file).with_suffix("")
    if not a.out:  # beside the log: checked as --out is
        try:
            at.out_dir(str(out))
        except argparse.ArgumentTypeError as e:
            raise GcsError(f"the plots' folder beside the log: {e} (give --out)") from None
    for line in write_replay_report(FsPath(a.file), out):
        print(line)
    print(f"plots in {out}")
    return 0


def cmd_status(a: argparse.Namespace) -> int:
    """``fm2gcs status URL``."""
    from gcs.cli.vehicle import status

    from gcs.protocol.signing import key_from_options

    return status(a.url, a.sysid, a.duration, connect_timeout_s=a.connect_timeout,
                  signing=key_from_options(a.signing_key_file))


def cmd_mission(a: argparse.Namespace) -> int:
    """``fm2gcs mission upload|download``."""
    from gcs.cli.vehicle import download_plan, upload_plan
    from gcs.protocol.signing import key_from_options

    key = key_from_options(a.signing_key_file)
    if a.action == "upload":
        lines = upload_plan(FsPath(a.file), a.to, a.sysid, a.connect_timeout, key)
    else:
        lines = download_plan(getattr(a, "from"), FsPath(a.file), a.sysid, a.connect_timeout, key)
    for line in lines:
        print(line)
    return 0


def cmd_signing(a: argparse.Namespace) -> int:
    """``fm2gcs signing setup``: give a vehicle a signing key."""
    from gcs.cli.vehicle import setup_signing
    from gcs.protocol.signing import SigningKey, key_from_options

    for line in setup_signing(a.to, SigningKey.from_file(a.key_file), a.sysid, key_from_options(a.signing_key_file),
                              a.connect_timeout):
        print(line)
    return 0


def cmd_reproduce(a: argparse.Namespace) -> int:
    """``fm2gcs reproduce case1|case2 --out DIR``."""
    from gcs.report.formation_report import reproduce

    out = FsPath(a.out)
    rep = reproduce(a.case, out)
    for line in rep.lines:
        print(line)
    print(f"figures, table.md, metrics.json and trajectories.csv in {out}")
    return 0


def cmd_demo(a: argparse.Namespace) -> int:
    """``fm2gcs demo``: the main job."""
    from gcs.jobs.flights import run_demo
    from planner.scenarios import PAPER_GOAL_IJK

    summary, lines = run_demo(FsPath(a.out), a.speed, a.goal or PAPER_GOAL_IJK)
    for line in lines:
        print(line)
    return fly_exit_status(summary)


#: Exit status of a flight cancelled by each signal (128 + the signal's number, as a shell reports it).
CANCEL_EXITS = {"cancelled (Ctrl-C)": EXIT_INTERRUPTED, "cancelled (SIGTERM)": 143, "cancelled (SIGHUP)": 129}


def cmd_fly(a: argparse.Namespace) -> int:
    """``fm2gcs fly``: fly a planned formation on any MAVLink vehicles."""
    from gcs.flight.options import AbortAction, FlightOptions, FlyMode
    from gcs.flight.events import LostPolicy
    from gcs.flight.preflight import PreflightOptions
    from gcs.jobs.flights import run_fly
    from gcs.report.plan_report import scenario_from_files
    from gcs.files.shape_spec import parse_shape
    from gcs.vehicles.connection import parse_connection
    from planner.fm2 import FlightLevel, FM2Params
    from planner.formation import FormationParams
    from planner.scenarios import PAPER_FLIGHT_LEVEL_CELLS, PAPER_GOAL_IJK, PAPER_START_IJK, Scenario, paper_scenario

    for url in a.connect:  # a bad connection string is refused before anything is planned or written
        parse_connection(url)
    from gcs.protocol.signing import key_from_options

    key = key_from_options(a.signing_key_file)  # before anything is planned: a bad key is bad input
    fence, origin = [], a.origin
    flat_ground = _ground_from_the_vehicles(a, key)
    if a.dem or flat_ground is not None:
        if a.grid or a.heightmap or a.origin:
            raise GcsError(f"{'--dem' if a.dem else 'a LAT,LON,AGL goal'} places the grid itself: give no --grid, "
                           "--heightmap or --origin with it")
        from gcs.maps.zone_grid import fence_items

        ms = _map_scenario(a, flat_ground)
        sc = Scenario(ms.name, ms.zoned.grid, ms.start_ijk, ms.goal_ijk)
        a.start, a.goal, origin = ms.start_ijk, ms.goal_ijk, ms.area.origin
        fence, kept_by_plan = fence_items(list(ms.zones))
        for z in kept_by_plan:
            print(f"zone {z.name!r} has a floor or ceiling, which PX4's fence cannot carry: the plan keeps out of it, "
                  f"the vehicles' fence does not hold it")
        level = a.flight_level
    elif a.grid or a.heightmap:
        _check_without_dem(a)
        sc = scenario_from_files(a.grid, a.heightmap, a.cell_m, a.nz, a.start, a.goal)
        level = a.flight_level
    else:
        _check_without_dem(a)
        sc = paper_scenario()
        level = a.flight_level if a.flight_level is not None else (PAPER_FLIGHT_LEVEL_CELLS if a.case == "case2" else None)
    fm2 = FM2Params(flight_level=FlightLevel(level)) if level else FM2Params()
    params = FormationParams(parse_shape(a.shape, sc.grid.cell_m), fm2=fm2, level_slowdown_gain=a.hold_level_gain)
    opts = FlightOptions(FlyMode(a.mode), a.rate, a.speed, max_tracking_cells=a.tracking_bound_cells,
                         abort_action=AbortAction(a.on_abort), lost_link_wait_s=a.lost_link_wait_s,
                         on_lost=LostPolicy(a.on_lost))
    events = []
    if a.events:
        from gcs.jobs.events_file import check_events, load_events

        if opts.mode is FlyMode.MISSION:
            raise GcsError("--events replan the formation in flight, which only --mode offboard can follow")
        events = load_events(a.events, a.zone_clearance_m)
        check_events(events, sc.grid, a.events)
    checks = PreflightOptions(max_distance_m=a.max_distance_m, endurance_s=a.endurance_s)
    summary, lines = run_fly(a.connect, FsPath(a.out), sc.grid, a.start or PAPER_START_IJK, a.goal or PAPER_GOAL_IJK,
                             params, origin, opts, anchor=a.anchor, checks=checks, signing=key, fence=fence,
                             events=events)
    if (a.dem or flat_ground is not None) and (FsPath(a.out) / "flight.tlog").is_file():
        from gcs.report.flown_map import write_flown_map

        lines += write_flown_map(FsPath(a.out), ms)[1]
    for line in lines:
        print(line)
    return fly_exit_status(summary)


def _ground_from_the_vehicles(a: argparse.Namespace, key) -> float | None:
    """For a LAT,LON,AGL goal: the start, when not given, over the leader's home (at the goal's height above
    the ground); and, without ``--dem``, the ground: flat at the leader's home altitude (PX4 SITL's ground),
    returned. Asks the vehicles where their homes are; None when nothing needs them."""
    from gcs.files.shape_spec import parse_shape
    from gcs.jobs.homes import leader_home, vehicle_homes
    from gcs.maps.scenario import GeoEndpoint, MapOptions

    if not isinstance(a.goal, GeoEndpoint) or (a.start is not None and a.dem):
        return None
    n = parse_shape(a.shape, a.cell_m or MapOptions.cell_m).n_vehicles
    print(f"asking the {n} vehicles where they stand")
    sysid, home = leader_home(vehicle_homes(a.connect, n, key), a.anchor)
    if a.start is None:
        a.start = GeoEndpoint(home.lat_deg, home.lon_deg, a.goal.height_agl_m)
        print(f"start: over vehicle {sysid}'s home ({home.lat_deg:.6f}, {home.lon_deg:.6f}), "
              f"{a.goal.height_agl_m:g} m above the ground")
    if a.dem:
        return None
    print(f"ground: flat at vehicle {sysid}'s home altitude, {home.alt_amsl_m + 0.0:.1f} m AMSL (as PX4 SITL's; "
          f"--dem FILE for real ground)")
    return home.alt_amsl_m


#: A vehicle not known to be landed and disarmed at the end (in its own failsafe, or still in the air).
EXIT_VEHICLE_LEFT = 3


def fly_exit_status(summary) -> int:
    """0 flown and all down; 3 a vehicle was left (its failsafe or the air: see the summary); else the
    signal's status for a cancel, 1 for an abort."""
    if not summary.all_landed_disarmed:
        return EXIT_VEHICLE_LEFT
    if summary.aborted in CANCEL_EXITS:
        return CANCEL_EXITS[summary.aborted]
    return 0 if summary.ok else 1
