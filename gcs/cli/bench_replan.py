"""``fm2gcs bench replan``: from an event to the first new setpoint, over 50 random events on the paper's
grid, for Case 1 and Case 2 (flight level 7): a zone dropped on the route ahead, a new goal, a follower
lost. Each replan runs as in flight: the event turned into obstacle cells on the event loop's side, the
plan made in a warm worker process from the formation's state at that moment, every vehicle's
trajectory blended in from its setpoint and converted to its NED frame. Printed: p50/p99 of the time
the new setpoints are ready, of the switch as flown (the switch waits for the lead time estimated from
the replan before, :mod:`gcs.flight.replanner`), side by side with a whole plan from the start, and how
many new plans would enter their zone. A replan comes in two parts: its first cycles, flown at once, then
the whole route, joined when it comes ("route" below). With ``--vehicles N``, a third case: N vehicles in a
block 60 m apart over the flat ground under PX4 SITL's vehicles (the plan of :mod:`gcs.cli.bench_swarm`), its
first part shorter (:func:`gcs.flight.replanner.first_cycles`)."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

TARGET_S = 1.0
#: Events a case; the large formation's (``--vehicles``) replans take seconds each.
EVENTS, LARGE_EVENTS = 50, 15


def _random_event(rng, plan, frame, k: int):
    """(kind, t_s, positions ``(n, 3)`` ENU now, the follower dropped or None, obstacle cells or None, goal,
    the formation's settings, the zone's (centre ENU (2,), radius m) or None) of event ``k``."""
    from gcs.jobs.events_file import zone_event
    from planner.replan import cylinder_cells
    from gcs.maps.zones import Zone, ZoneKind
    from planner.shapes import Shape

    g, params = plan.grid, plan.params
    lead = plan.trajectories[0]
    goal = tuple(int(v) for v in np.rint(plan.leader_route[-1]))
    kind = ("zone", "goal", "lost")[k % 3]
    while True:
        t = float(rng.uniform(0.1, 0.75) * lead.duration_s)
        here = np.array([np.interp(t, tr.t_s, tr.position_enu_m[:, a]) for tr in plan.trajectories for a in range(3)])
        here = here.reshape(-1, 3)
        if kind == "zone":
            ahead = min(t + rng.uniform(20, 80), lead.duration_s)
            c = np.array([np.interp(ahead, lead.t_s, lead.position_enu_m[:, a]) for a in range(3)])
            lat, lon, _ = frame.to_geodetic(c)
            zone = Zone(f"zone {k}", ZoneKind.EXCLUSION, centre=(lat, lon), radius_m=float(rng.uniform(30, 60)))
            mask = zone_event(zone, None, 15.0).zone_cells(g, frame)
            cells = g.enu_to_cell(here)
            if not mask[tuple(np.clip(cells, 0, np.array(g.shape) - 1).T)].any():
                return kind, t, here, None, mask, goal, params, (c[:2], zone.radius_m)
        elif kind == "goal":
            cand = (int(rng.integers(5, g.shape[0] - 5)), int(rng.integers(5, g.shape[1] - 5)), 0)
            top = g.surface_at(cand[0], cand[1])
            new = (cand[0], cand[1], int(top + 3 + (params.fm2.flight_level.level_cells if params.fm2.flight_level else 0)))
            if new[2] < g.shape[2] - 2 and g.is_free(new):
                return kind, t, here, None, None, new, params, None
        else:
            drop = int(rng.integers(1, params.shape.n_vehicles))
            keep = [j for j in range(params.shape.n_followers) if j != drop - 1]
            p2 = replace(params, shape=Shape(params.shape.offsets_cells[keep], params.shape.has_leader))
            others = np.delete(here, drop, axis=0)
            r = min(params.safe_distance_cells * g.cell_m, np.linalg.norm(others[:, :2] - here[drop, :2], axis=1).min()
                    - 1.5 * g.cell_m)
            mask = cylinder_cells(g, here[drop], max(r, 0.0))
            return kind, t, here, drop, mask, goal, p2, None


def _one_case(case: str, make_plan, events: int, pool, rng, frame) -> dict:
    from gcs.flight.frames import trajectory_to_vehicle_ned
    from gcs.flight.replanner import FIRST_LEAD_S, first_cycles, next_lead_s, replan_job
    from gcs.protocol.geo import NedFrame
    from planner.formation_model import FormationNow
    from planner.replan import blend_into, sample

    t0 = time.perf_counter()
    plan = make_plan()
    whole_s = time.perf_counter() - t0
    ned = NedFrame(frame.origin)
    ready, switch, whole, failed, entered, lead = [], [], [], 0, 0, FIRST_LEAD_S
    why_not: list[str] = []  # each event that found no way: its kind and the planner's words
    n_first = first_cycles(len(plan.trajectories))
    for k in range(events):
        kind, t, here, drop, mask, goal, params, zone = _random_event(rng, plan, frame, k)
        vel = np.array([sample(tr, t)[1] for tr in plan.trajectories])
        if drop is not None:
            here, vel = np.delete(here, drop, axis=0), np.delete(vel, drop, axis=0)
        t_event = time.perf_counter()
        job = (replan_job, plan.grid, FormationNow(plan.grid.enu_to_index(here), vel), goal, params, mask)
        first, rest = pool.submit(*job, first_cycles(len(here))), pool.submit(*job)
        plans = [first.result()]
        if isinstance(plans[0], str):
            failed += 1
            why_not.append(f"{kind} at {t:.0f} s: {plans[0]}")
            rest.result()
            continue
        for j in range(len(here)):  # the first new setpoints: blended in, in each vehicle's frame
            trajectory_to_vehicle_ned(blend_into(here[j], vel[j], plans[0].trajectories[j], params.limits), frame, ned)
        done = time.perf_counter()
        plans.append(rest.result())
        whole.append(time.perf_counter() - t_event)
        ready.append(done - t_event)
        switch.append(max(done - t_event, lead))
        lead = next_lead_s(done - t_event)
        if zone is not None:  # any sample of the new trajectories inside the zone itself
            centre, radius = zone
            entered += int(any(np.linalg.norm(tr.position_enu_m[:, :2] - centre, axis=1).min() < radius
                               for pl in plans if not isinstance(pl, str) for tr in pl.trajectories))
    pct = lambda a, q: round(float(np.percentile(a, q)), 3) if a else None  # noqa: E731
    return {"case": case, "vehicles": len(plan.trajectories), "events": events, "no_way": failed,
            "first_part_flight_s": n_first * plan.params.cycle_s, "whole_plan_s": round(whole_s, 3),
            "ready_p50_s": pct(ready, 50), "ready_p99_s": pct(ready, 99),
            "switch_p50_s": pct(switch, 50), "switch_p99_s": pct(switch, 99),
            "whole_route_p50_s": pct(whole, 50), "whole_route_p99_s": pct(whole, 99),
            "ratio_p99_to_target": round(pct(switch, 99) / TARGET_S, 2) if switch else None,
            "ratio_p50_to_whole_plan": round(pct(ready, 50) / whole_s, 2) if ready else None,
            "new_plans_entering_their_zone": entered, "no_way_why": why_not}


def bench_replan(args) -> dict:
    """The benchmark (see the module docstring)."""
    from gcs.flight.planning_pool import _warm, planning_pool
    from gcs.flight.placement import DEFAULT_ORIGIN
    from gcs.protocol.geo import EnuFrame

    quiet = getattr(args, "json", False)
    rng = np.random.default_rng(getattr(args, "seed", 0))
    frame = EnuFrame(DEFAULT_ORIGIN)
    from gcs.jobs.flights import plan_case

    runs = [("case1", lambda: plan_case("case1"), EVENTS), ("case2", lambda: plan_case("case2"), EVENTS)]
    n = getattr(args, "vehicles", None)
    if n:
        from gcs.cli.bench_swarm import flat_ground_plan

        runs.append((f"block{n}", lambda: flat_ground_plan(n, only_cycles=None), LARGE_EVENTS))
    with planning_pool(1) as pool:  # as in flight
        pool.submit(_warm).result()
        cases = [_one_case(name, make, events, pool, rng, frame) for name, make, events in runs]
    if not quiet:
        print(f"{'case':8} {'vehicles':>8} {'ready p50':>10} {'ready p99':>10} {'switch p50':>11} {'switch p99':>11} "
              f"{'route p99':>10} {'1st part':>9} {'whole plan':>11} {'no way':>7} {'in zone':>8}")
        for c in cases:
            print(f"{c['case']:8} {c['vehicles']:8d} {c['ready_p50_s']:9.3f}s {c['ready_p99_s']:9.3f}s "
                  f"{c['switch_p50_s']:10.3f}s {c['switch_p99_s']:10.3f}s {c['whole_route_p99_s']:9.3f}s "
                  f"{c['first_part_flight_s']:8.0f}s {c['whole_plan_s']:10.3f}s {c['no_way']:4d}/{c['events']:<2d} "
                  f"{c['new_plans_entering_their_zone']:8d}")
        for c in cases:
            for why in c["no_way_why"]:
                print(f"{c['case']}: no way: {why}")
        print(f"target: first new setpoint <= {TARGET_S:g} s (p99); events in turn: zone ahead, new goal, follower "
              "lost; '1st part': the flight its first part covers (vehicles' s), to compare with the route's p99")
    return {"benchmark": "replan", "target_s": TARGET_S, "cases": cases}
