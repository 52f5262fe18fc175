"""SUMO backend, its input files generated from a scenario: network (netconvert from plain XML),
vehicle types, flows and the simulation arguments. No libsumo here; see `epgsim.sim.sumo.backend`.

Geometry: SUMO's frame is used as the world frame directly. Every mainline node lies at
y = n_lanes * lane_width and SUMO spreads lanes to the right of the edge line, so the mainline
covers 0 <= y <= n_lanes * lane_width and the acceleration lane -lane_width <= y <= 0, exactly
the world frame of `epgsim.core`.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import sumolib

from epgsim.core import STEP_S, Category
from epgsim.scenario import Scenario, demand_per_lane_vph

#: SUMO's own step [s]: one per epgsim step (Krauss and LC2013 at 5 Hz; lane changes still take 3 s)
SIM_STEP_S = STEP_S


@dataclass(frozen=True)
class VehicleClass:
    """One SUMO vType variant of a category (sizes from NGSIM-like fleets)."""

    type_id: str
    category: Category
    share: float  # within its category
    length_m: float
    width_m: float
    accel_scale: float = 1.0
    max_speed_mps: float = 45.0
    speed_factor_scale: float = 1.0
    vclass: str = "passenger"


VEHICLE_CLASSES = (
    VehicleClass("car_compact", Category.CAR, 0.35, 4.3, 1.75),
    VehicleClass("car_mid", Category.CAR, 0.45, 4.8, 1.85),
    VehicleClass("car_large", Category.CAR, 0.20, 5.4, 2.0),
    VehicleClass("truck_box", Category.TRUCK, 0.4, 12.0, 2.5, 0.5, 27.0, 0.9, "truck"),
    VehicleClass("truck_semi", Category.TRUCK, 0.6, 16.0, 2.55, 0.4, 25.0, 0.88, "trailer"),
    VehicleClass("motorcycle", Category.MOTORCYCLE, 1.0, 2.2, 0.8, 1.4, 45.0, 1.05, "motorcycle"),
)
TYPE_BY_ID = {v.type_id: v for v in VEHICLE_CLASSES}
EGO_TYPE = "ego"


def _segments(s: Scenario) -> list[tuple[float, float, int, float]]:
    """Mainline pieces (x_from, x_to, lanes, speed limit) split at the merge and bottleneck."""
    road = s.road
    cuts = {0.0, road.length_m}
    if road.ramp is not None:
        cuts |= {road.ramp.merge_x_m, road.ramp.merge_x_m + road.ramp.accel_lane_length_m}
    if road.bottleneck is not None:
        b = road.bottleneck
        cuts |= {b.start_x_m, min(b.start_x_m + b.length_m, road.length_m)}
    xs = sorted(cuts)
    out = []
    for a, b in zip(xs[:-1], xs[1:]):
        mid = (a + b) / 2
        lanes = road.lanes
        if road.ramp is not None and road.ramp.merge_x_m <= mid < road.ramp.merge_x_m + road.ramp.accel_lane_length_m:
            lanes += 1
        speed = road.speed_limit_mps
        bn = road.bottleneck
        if bn is not None and bn.start_x_m <= mid < bn.start_x_m + bn.length_m:
            speed = min(speed, bn.speed_limit_mps)
        out.append((a, b, lanes, speed))
    return out


def write_network(s: Scenario, workdir: Path) -> Path:
    """Plain XML -> netconvert -> ``net.net.xml``. Returns the network path (``sumo_net``: the
    user's network file itself, which SUMO only reads)."""
    road = s.road
    if road.type == "sumo_net":
        workdir.mkdir(parents=True, exist_ok=True)
        return Path(road.net_file)
    w = road.lane_width_m
    y0 = road.lanes * w
    segs = _segments(s)
    nodes = [f'<node id="n{i}" x="{a:.2f}" y="{y0:.2f}"/>' for i, (a, _, _, _) in enumerate(segs)]
    nodes.append(f'<node id="n{len(segs)}" x="{road.length_m:.2f}" y="{y0:.2f}"/>')
    edges = [
        f'<edge id="m{i}" from="n{i}" to="n{i + 1}" numLanes="{lanes}" speed="{speed:.3f}" width="{w:.3f}"/>'
        for i, (_, _, lanes, speed) in enumerate(segs)
    ]
    if road.ramp is not None:
        r = road.ramp
        merge_idx = next(i for i, seg in enumerate(segs) if abs(seg[0] - r.merge_x_m) < 1e-6)
        # The ramp's last segment must meet the acceleration lane at an angle: a parallel one
        # gets wired into the leftmost lane, a long straight angle pulls the junction back.
        xs, ys = r.merge_x_m - r.ramp_length_m, -8.0 * w
        nodes.append(f'<node id="r0" x="{xs:.2f}" y="{ys:.2f}"/>')
        shape = f"{xs:.2f},{ys:.2f} {r.merge_x_m - 0.25 * r.ramp_length_m:.2f},{-2.0 * w:.2f} {r.merge_x_m:.2f},{-0.5 * w:.2f}"
        edges.append(
            f'<edge id="ramp" from="r0" to="n{merge_idx}" numLanes="1" speed="{min(road.speed_limit_mps, 22.0):.3f}" '
            f'width="{w:.3f}" shape="{shape}"/>'
        )
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "net.nod.xml").write_text("<nodes>\n" + "\n".join(nodes) + "\n</nodes>\n")
    (workdir / "net.edg.xml").write_text("<edges>\n" + "\n".join(edges) + "\n</edges>\n")
    net = workdir / "net.net.xml"
    cmd = [sumolib.checkBinary("netconvert"), "-n", str(workdir / "net.nod.xml"), "-e", str(workdir / "net.edg.xml"),
           "-o", str(net), "--no-turnarounds", "--offset.disable-normalization", "true", "--no-warnings", "true"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"netconvert failed: {done.stderr.strip()}")
    return net


def mainline_edges(s: Scenario) -> list[str]:
    if s.road.type == "sumo_net":
        return list(s.road.route)
    return [f"m{i}" for i in range(len(_segments(s)))]


def _entry_routes(s: Scenario) -> dict[str, list[str]]:
    """``sumo_net``: a route (id -> edges) from every entry edge other than the road's first, to
    the road's last edge or else the nearest exit (`epgsim.sumo_files.route_to`)."""
    from epgsim.sumo_files import read_net, route_to, summarise_network

    route = s.road.route
    net = read_net(s.road.net_file)
    exits = (route[-1],) + tuple(sorted(e.getID() for e in net.getEdges() if e.getFunction() == "" and not e.getOutgoing()))
    out = {}
    for i, entry in enumerate(e for e in summarise_network(s.road.net_file, route).entry_edges if e != route[0]):
        path = route_to(net, entry, exits)
        if path is not None:
            out[f"r_entry{i}"] = list(path)
    return out


def write_routes(s: Scenario, workdir: Path, seed: int) -> tuple[Path, dict[str, int]]:
    """vTypes and every vehicle's departure, drawn here from ``seed`` (Poisson arrivals per
    lane and on the ramp, class, desired-speed factor). Drawing them in epgsim rather than with
    SUMO's flow randomness keeps a reloaded state exact: SUMO's insertion RNG is not restored.
    Also returns epgsim's integer id of every vehicle (1, 2, ... in departure order; the ego is
    0), the same in every branch.
    """
    import numpy as np

    b = s.traffic.behaviour
    mix = {Category.CAR: s.traffic.mix.car, Category.TRUCK: s.traffic.mix.truck,
           Category.MOTORCYCLE: s.traffic.mix.motorcycle}
    types = []
    for v in VEHICLE_CLASSES:
        types.append(
            f'<vType id="{v.type_id}" vClass="{v.vclass}" length="{v.length_m}" width="{v.width_m}" '
            f'minGap="{b.min_gap_m}" accel="{b.accel_mps2 * v.accel_scale:.3f}" decel="{b.decel_mps2}" '
            f'emergencyDecel="9.0" sigma="{b.imperfection}" tau="{b.time_headway_s}" maxSpeed="{v.max_speed_mps}" '
            f'speedFactor="1" speedDev="0" '
            f'lcStrategic="{b.lc_strategic}" lcCooperative="{b.lc_cooperative}" lcSpeedGain="{b.lc_speed_gain}" '
            f'lcKeepRight="{b.lc_keep_right}"/>'
        )
    ego = s.ego
    types.append(
        f'<vType id="{EGO_TYPE}" vClass="passenger" length="{ego.length_m}" width="{ego.width_m}" minGap="0.5" '
        f'accel="{ego.comfort.accel_max_mps2}" decel="{ego.comfort.decel_max_mps2}" emergencyDecel="9.0" sigma="0" '
        f'maxSpeed="50" speedFactor="1" speedDev="0"/>'
    )
    route_edges = {"r_main": mainline_edges(s)}  # route id -> its edges
    sources = [(f"l{lane}", "r_main", str(s.road.lanes - 1 - lane), vph)
               for lane, vph in enumerate(demand_per_lane_vph(s))]
    if s.road.type == "sumo_net":
        if s.traffic.source == "files":
            sources = []  # only the route files' vehicles drive (the ego still needs r_main)
        elif s.road.entry_demand_vph > 0:
            for i, (rid, path) in enumerate(_entry_routes(s).items()):
                route_edges[rid] = path  # "r": tagged as a generated ramp's vehicles
                sources.append((f"r{i or ''}", rid, "best", s.road.entry_demand_vph))
    if s.road.ramp is not None:
        route_edges["r_ramp"] = ["ramp", *mainline_edges(s)[_merge_segment(s):]]
        sources.append(("r", "r_ramp", "0", s.road.ramp.demand_vph))
    routes = [f'<route id="{rid}" edges={quoteattr(" ".join(e))}/>' for rid, e in route_edges.items()]
    rng = np.random.default_rng([seed, 0x5EED])
    shares = np.array([mix[v.category] * v.share for v in VEHICLE_CLASSES])
    shares = shares / shares.sum()
    end_s = s.traffic.warmup_s + s.duration_s + 30.0
    vehicles = []
    allowed = _allowed_classes(s, route_edges, sources)
    for tag, route, lane, vph in sources:
        if vph <= 0:
            continue
        t = rng.exponential(3600.0 / vph)
        k = 0
        while t < end_s:
            v = VEHICLE_CLASSES[int(rng.choice(len(VEHICLE_CLASSES), p=shares))]
            if allowed is not None and v.vclass not in allowed[tag]:
                v = TYPE_BY_ID["car_mid"]  # a class the user's road forbids there: a car instead
            sf = float(np.clip(rng.normal(b.speed_factor_mean, b.speed_factor_dev), 0.5, 1.6)) * v.speed_factor_scale
            vehicles.append((round(t, 1), f"{tag}.{k}", v.type_id, route, lane, sf))
            k += 1
            t += rng.exponential(3600.0 / vph)
    vehicles.sort(key=lambda r: (r[0], r[1]))
    rows = [
        f'<vehicle id="{vid}" type="{typ}" route="{route}" depart="{t:.1f}" departLane="{lane}" '
        f'departSpeed="max" departPos="base" speedFactor="{sf:.4f}"/>'
        for t, vid, typ, route, lane, sf in vehicles
    ]
    text = "<routes>\n" + "\n".join(types + routes + rows) + "\n</routes>\n"
    path = workdir / f"routes-{seed}.rou.xml"
    path.write_text(text)
    return path, {vid: k + 1 for k, (_, vid, *_rest) in enumerate(vehicles)}


def _allowed_classes(s: Scenario, route_edges: dict[str, list[str]],
                     sources: list[tuple[str, str, str, float]]) -> dict | None:
    """``sumo_net``: per source tag, the SUMO vehicle classes of `VEHICLE_CLASSES` that every
    edge of its route (and its departure lane) allows; None on a generated road (all of them)."""
    if s.road.type != "sumo_net":
        return None
    from epgsim.sumo_files import read_net

    net = read_net(s.road.net_file)
    out = {}
    for tag, route, lane, _ in sources:
        edges = [net.getEdge(e) for e in route_edges[route]]
        first = edges[0].getLanes()[int(lane)] if lane.isdigit() else None
        out[tag] = {v.vclass for v in VEHICLE_CLASSES
                    if all(e.allows(v.vclass) for e in edges) and (first is None or first.allows(v.vclass))}
    return out


def _merge_segment(s: Scenario) -> int:
    return next(i for i, seg in enumerate(_segments(s)) if abs(seg[0] - s.road.ramp.merge_x_m) < 1e-6)


def write_user_files(s: Scenario, workdir: Path) -> tuple[Path | None, Path | None, tuple[str, ...]]:
    """``sumo_net``: the route files' vehicles, repaired (`epgsim.sumo_routes`; without the one
    the ego takes over), and the additional files' vehicle types, written into ``workdir``; and
    the ids of the route files' vehicles in file order. (None, None, ()) when they do not drive."""
    from xml.etree import ElementTree as ET

    from epgsim.sumo_routes import read_route_files, read_vehicle_types

    road = s.road
    if road.type != "sumo_net" or s.traffic.source == "epgsim" or not road.route_files:
        return None, None, ()
    files = read_route_files([Path(p) for p in road.route_files], Path(road.net_file))
    routes = files.write(workdir / "files.rou.xml", without=s.ego.take_over)
    adds = None
    if road.additional_files:
        root, _ = read_vehicle_types([Path(p) for p in road.additional_files])
        adds = workdir / "files.add.xml"
        ET.ElementTree(root).write(adds, encoding="unicode")
    return routes, adds, tuple(v.id for v in files.vehicles)


def sumo_args(s: Scenario, net: Path, routes: Path | list[Path], seed: int, collisions: bool = True,
              additional: Path | None = None) -> list[str]:
    """Command line of the simulation. Exact branching relies on ``--save-state.rng`` and a
    full reload (docs/backends.md, "SUMO: exact branching by state reload"); collisions are
    kept ("warn") so they can be reported.
    ``collisions=False`` turns SUMO's own collision check off ("none"): about 35% faster steps
    at 450 vehicles, and the same dynamics (measured: every position equal, 0.0 m, over 20 s
    from one state with "warn" and "none"; a "warn" collision changes nothing in the motion)."""
    return [
        "sumo", "-n", str(net), "-r", ",".join(map(str, routes if isinstance(routes, list) else [routes])),
        *(["-a", str(additional)] if additional is not None else []),
        "--step-length", str(SIM_STEP_S), "--seed", str(seed),
        "--lanechange.duration", str(s.traffic.behaviour.lane_change_duration_s),
        "--collision.action", "warn" if collisions else "none", "--collision.check-junctions", "true", "--collision.mingap-factor", "0",
        "--save-state.rng", "true", "--save-state.precision", "17",
        "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
        "--default.speeddev", "0", "--time-to-teleport", f"{s.traffic.teleport_after_s:g}", "--max-depart-delay", "5",
        # read the departures 1 s ahead, not SUMO's 200 s: a saved state then holds only the
        # vehicles about to depart instead of ~250 pending ones, and a reload costs ~40% less
        # (measured 100 -> 60 ms at 380 vehicles); the motion is the same (tested)
        "--route-steps", "1",
    ]
