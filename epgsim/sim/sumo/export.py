"""A scenario as plain SUMO files (`epgsim export`), and a closed loop's replay in SUMO.

`export_scenario` writes what `sumo -c DIR/<name>.sumocfg` (or ``sumo-gui``) needs: the network
and the traffic exactly as the SUMO backend builds them (`network.write_network`,
`network.write_routes` for the seed, and on a ``sumo_net`` road the route files' vehicles), the
simulation's options (`network.sumo_args`, as the backend runs them), and the ego as a SUMO
vehicle ``ego`` that drives its ``keep`` plan: it departs at the warm-up's end
(``traffic.warmup_s``) at its start position and lane, at its start speed, and holds that speed
in its lane (its vType never changes lanes, its desired speed is its start speed on every edge,
Krauss with sigma 0 behind a slower leader). Two things differ from epgsim's own run, where the
ego is epgsim's kinematics placed by ``moveToXY``: SUMO drives the exported ego, and the vehicles
that epgsim takes out to make room at the ego's insertion are there, so SUMO may delay the ego's
departure until its place is free.

`write_replay` adds the closed loop's own ego paths (one CSV per selector) and ``replay.py``, a
TraCI script that plays the same traffic and moves the ego along a recorded path with
``moveToXY``, as the SUMO backend does (docs/sumo_export.md).
"""

from __future__ import annotations

import csv
import io
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import sumolib

from epgsim.atomic import write_json, write_text
from epgsim.core import Scene
from epgsim.scenario import Scenario
from epgsim.sim.sumo import network as N
from epgsim.sim.sumo.reading import EGO

#: the exported ego's vehicle type: it keeps its lane and its speed
KEEP_TYPE = "ego_keep"
#: the share of the road's speed limit the exported ego starts at when ``ego.speed_mps`` is unset
START_SPEED_SHARE = 0.8
#: options of `network.sumo_args` that only matter to epgsim's saved states
_STATE_ONLY = {"save-state.rng", "save-state.precision"}
_FILE_OPTIONS = {"-n": "net-file", "-r": "route-files", "-a": "additional-files"}


@dataclass(frozen=True)
class Export:
    """What `export_scenario` wrote into ``folder`` (file names relative to it)."""

    folder: Path
    config: str
    network: str
    routes: tuple[str, ...]  # the traffic's route files (without the ego's)
    additional: str | None
    ego_routes: str
    ego_depart_s: float
    ego_speed_mps: float
    end_s: float
    ids: dict[str, int]  # SUMO id -> epgsim's integer id of every vehicle of `network.write_routes`
    notes: tuple[str, ...]


def ego_start_speed_mps(s: Scenario, first_edge_speed_mps: float) -> float:
    """The exported ego's start speed [m/s]: ``ego.speed_mps``, else 0.8 x ``road.speed_limit_mps``
    capped by the speed limit of the first edge of the road (epgsim's own run starts it at the
    speed of the traffic around it, which a file cannot know before the warm-up)."""
    if s.ego.speed_mps is not None:
        return float(s.ego.speed_mps)
    return float(min(START_SPEED_SHARE * s.road.speed_limit_mps, first_edge_speed_mps))


def _copy_in(path: Path, folder: Path) -> str:
    """``path`` as a file of ``folder`` (copied there if it is elsewhere); its name there."""
    path = Path(path)
    if path.resolve().parent != folder.resolve():
        shutil.copyfile(path, folder / path.name)
    return path.name


def _route_edges(routes_file: Path, route_id: str = "r_main") -> list[str]:
    for r in sumolib.xml.parse(str(routes_file), "route"):
        if r.id == route_id:
            return r.edges.split()
    raise ValueError(f"{routes_file}: no route {route_id!r}")


def _ego_departure(s: Scenario, net, edges: list[str]) -> tuple[list[str], int, float]:
    """(the ego's route: the road's edges from the one it starts on, its SUMO lane index there,
    its front bumper's position on that edge [m]). Generated roads: the world frame is SUMO's, so
    the nearest lane of those edges to its place; ``sumo_net``: along the route's edges."""
    front_x = s.ego_start_x_m + s.ego.length_m / 2.0
    if s.road.type != "sumo_net":
        y = (s.road.lanes - s.ego.lane - 0.5) * s.road.lane_width_m
        best = None
        for i, eid in enumerate(edges):
            for lane in net.getEdge(eid).getLanes():
                pos, dist = sumolib.geomhelper.polygonOffsetAndDistanceToPoint(
                    (front_x, y), lane.getShape(), perpendicular=False)
                if best is None or dist < best[0] - 1e-9:
                    best = (dist, i, lane.getIndex(), pos)
        _, i, lane_index, pos = best
        return edges[i:], lane_index, float(min(max(pos, 0.0), net.getEdge(edges[i]).getLength()))
    along = 0.0
    for i, eid in enumerate(edges):
        edge = net.getEdge(eid)
        if front_x < along + edge.getLength() or i == len(edges) - 1:
            lane_index = min(max(edge.getLaneNumber() - 1 - s.ego.lane, 0), edge.getLaneNumber() - 1)
            return edges[i:], lane_index, float(min(max(front_x - along, 0.0), edge.getLength()))
        along += edge.getLength()
    raise ValueError("the road has no edges")


def _ego_routes_text(s: Scenario, net, edges: list[str], depart_s: float, speed_mps: float) -> str:
    route, lane, pos = _ego_departure(s, net, edges)
    slowest = min(net.getEdge(e).getSpeed() for e in route)
    # desired speed = min(maxSpeed, speedFactor x the lane's limit): its start speed on every edge
    factor = max(1.0, math.ceil(speed_mps / max(slowest, 0.1) * 1000.0) / 1000.0)
    c = s.ego.comfort
    return (
        "<routes>\n"
        f'    <vType id="{KEEP_TYPE}" vClass="passenger" length="{s.ego.length_m:g}" width="{s.ego.width_m:g}" '
        f'minGap="2" accel="{c.accel_max_mps2:g}" decel="{c.decel_max_mps2:g}" emergencyDecel="9" sigma="0" '
        f'tau="1.2" maxSpeed="{max(speed_mps, 0.1):.3f}" speedFactor="{factor:.3f}" speedDev="0" '
        f'lcStrategic="-1" lcCooperative="0" lcSpeedGain="0" lcKeepRight="0" lcOvertakeRight="0" '
        f'lcOpposite="0" color="1,0,0"/>\n'
        f'    <route id="r_ego" edges={quoteattr(" ".join(route))}/>\n'
        f'    <vehicle id="{EGO}" type="{KEEP_TYPE}" route="r_ego" depart="{depart_s:.2f}" departLane="{lane}" '
        f'departPos="{pos:.2f}" departSpeed="{speed_mps:.3f}" arrivalPos="max" insertionChecks="collision"/>\n'
        "</routes>\n"
    )


def config_text(args: list[str], files: dict[str, str], end_s: float) -> str:
    """A ``.sumocfg`` of `network.sumo_args`' options, its files replaced by ``files`` (option
    name -> comma-separated names relative to the configuration), running until ``end_s``."""
    opts: dict[str, str] = {}
    rest = args[1:]
    for key, value in zip(rest[::2], rest[1::2]):
        name = _FILE_OPTIONS.get(key, key.lstrip("-"))
        if name not in _STATE_ONLY:
            opts[name] = value
    opts.update(files)
    opts.setdefault("begin", "0")
    opts["end"] = f"{end_s:g}"
    lines = [f"    <{k} value={quoteattr(v)}/>" for k, v in opts.items()]
    return "<configuration>\n" + "\n".join(lines) + "\n</configuration>\n"


def export_scenario(s: Scenario, folder: Path, seed: int) -> Export:
    """Write scenario ``s`` with traffic of ``seed`` as plain SUMO files into ``folder`` (created;
    the caller checks that it may be written). Returns what was written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    notes = []
    if s.backend != "sumo":
        notes.append(f"{s.name} runs on {s.backend}: the exported road is the same, but its traffic is SUMO's "
                     "(Krauss, LC2013) with the scenario's demand and drivers, not highway-env's vehicles")
    take_over = getattr(s.ego, "take_over", None)
    if take_over is not None:
        notes.append(f"ego.take_over: the route files' vehicle {take_over!r}, which epgsim drives as the ego, is "
                     f"left out; the exported ego starts in lane {s.ego.lane} at {s.ego_start_x_m:g} m instead "
                     "(ego.lane, ego.start_x_m)")
    net_path = N.write_network(s, folder)
    network = _copy_in(net_path, folder)
    routes_path, ids = N.write_routes(s, folder, seed)
    routes = [_copy_in(routes_path, folder)]
    additional = None
    write_user_files = getattr(N, "write_user_files", None)  # sumo_net: the route files' own vehicles
    if write_user_files is not None:
        files, adds, _ = write_user_files(s, folder)
        if files is not None:
            routes.append(_copy_in(files, folder))
        if adds is not None:
            additional = _copy_in(adds, folder)
    net = sumolib.net.readNet(str(folder / network))
    edges = _route_edges(folder / routes[0])
    depart_s = float(s.traffic.warmup_s)
    speed = ego_start_speed_mps(s, net.getEdge(edges[0]).getSpeed())
    ego_routes = "ego.rou.xml"
    write_text(folder / ego_routes, _ego_routes_text(s, net, edges, depart_s, speed))
    end_s = depart_s + float(s.duration_s)
    args = N.sumo_args(s, folder / network, [folder / r for r in routes], seed, collisions=True,
                       **({"additional": folder / additional} if additional else {}))
    files = {"net-file": network, "route-files": ",".join([*routes, ego_routes])}
    if additional:
        files["additional-files"] = additional
    config = f"{s.name}.sumocfg"
    write_text(folder / config, config_text(args, files, end_s))
    return Export(folder, config, network, tuple(routes), additional, ego_routes, depart_s, speed, end_s, ids,
                  tuple(notes))


# -- replaying a closed loop ---------------------------------------------------------------------

REPLAY_SCRIPT = "replay.py"
REPLAY_INFO = "replay.json"


def ego_path_rows(scenes: list[Scene], length_m: float, depart_s: float) -> list[tuple[float, ...]]:
    """The ego of ``scenes`` (a selector's main line) as SUMO places it: per Scene, the SUMO time
    [s] of the step it is placed before, its front bumper x, y [m], SUMO angle [deg] (clockwise
    from north) and speed along the road [m/s] (`SumoBackend._place_ego`). Scene k is placed
    before the step from ``depart_s + 0.2 k``."""
    rows = []
    for k, sc in enumerate(scenes):
        e = sc.ego_index
        (x, y), h = sc.xy[e], float(sc.heading[e])
        rows.append((round(depart_s + k * N.SIM_STEP_S, 6), float(x + length_m / 2.0 * math.cos(h)),
                     float(y + length_m / 2.0 * math.sin(h)), 90.0 - math.degrees(h), float(sc.velocity[e, 0])))
    return rows


def write_replay(export: Export, s: Scenario, trajectories: dict[str, list[Scene]], default: str) -> list[str]:
    """Beside `export_scenario`'s files: ``ego_<selector>.csv`` (`ego_path_rows`) per selector,
    ``replay.json`` (what the script needs) and ``replay.py``. Returns the names written."""
    if s.road.type == "sumo_net":
        raise ValueError("a sumo_net road's world frame follows its route, not SUMO's coordinates: "
                         "its closed loop cannot be replayed with moveToXY yet")
    inverse = {v: k for k, v in export.ids.items()}
    names = []
    for sel, scenes in trajectories.items():
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["time_s", "front_x_m", "front_y_m", "angle_deg", "speed_mps"])
        w.writerows([f"{v:.6f}" for v in row] for row in ego_path_rows(scenes, s.ego.length_m, export.ego_depart_s))
        write_text(export.folder / f"ego_{sel}.csv", buf.getvalue())
        names.append(f"ego_{sel}.csv")
    first = next(iter(trajectories.values()))[0]
    present = sorted(inverse[int(i)] for i in first.ids if int(i) in inverse)
    write_json(export.folder / REPLAY_INFO, {
        "config": export.config, "route_files": list(export.routes), "ego_depart_s": export.ego_depart_s,
        "end_s": export.end_s,
        "default_selector": default, "selectors": list(trajectories),
        "ego_type": N.EGO_TYPE, "ego_route": "r_main",
        # epgsim makes room for the ego at its insertion: vehicles of its lane this close to its
        # start that the run's first Scene does not have are taken out (`SumoBackend._insert_ego`)
        "ego_lane_y_m": float((s.road.lanes - s.ego.lane - 0.5) * s.road.lane_width_m),
        "lane_width_m": float(s.road.lane_width_m), "ego_start_x_m": float(s.ego_start_x_m),
        "make_room_m": 60.0, "present_at_insertion": present,
    })
    write_text(export.folder / REPLAY_SCRIPT, (Path(__file__).parent / "replay_template.py").read_text())
    return [*names, REPLAY_INFO, REPLAY_SCRIPT]
