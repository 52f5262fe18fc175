"""A user's own SUMO files: a configuration (``.sumocfg``), a network (``.net.xml``), route and
additional files, read with sumolib and the standard XML parser (no simulation here; the SUMO
backend, `epgsim.sim.sumo`, runs what this module prepares).

- `read_sumocfg`: the files and the settings of a configuration;
- `summarise_network`: the road epgsim sees in a network: its reference route (the x axis of
  the world frame, `epgsim.curvilinear.RouteFrame`), lanes, lane width, speed limit, length and
  entry edges;
- `read_route_files`: the vehicles of route files, their routes repaired where SUMO would
  refuse them (a repeated edge, two edges without a connection), ready to be written into the
  run's own directory (`RouteFiles.write`): SUMO never reads or writes in the user's folder.

Errors are `SumoFilesError` naming the file; `epgsim.scenario` reports them under the field that
named the file.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sumolib

from epgsim.curvilinear import RouteFrame, offset_polyline

#: at most this many entry-to-exit paths are compared when the reference route is chosen
MAX_PATHS = 20000
#: the vehicle classes that make a lane a road lane (`summarise_network`)
ROAD_CLASS = "passenger"


class SumoFilesError(Exception):
    """A SUMO file that cannot be used."""

    def __init__(self, path: str | Path, message: str):
        self.path, self.message = str(path), message
        super().__init__(f"{path}: {message}")


# -- configuration -------------------------------------------------------------------------
@dataclass(frozen=True)
class SumoConfig:
    """What epgsim uses of a ``.sumocfg`` (paths absolute); ``settings``: every other option
    given, by name (the value as written)."""

    path: Path
    net_file: Path
    route_files: tuple[Path, ...]
    additional_files: tuple[Path, ...]
    settings: dict[str, str] = field(default_factory=dict)


def _split_files(value: str, base: Path) -> tuple[Path, ...]:
    return tuple(base / v.strip() for v in value.replace(";", ",").split(",") if v.strip())


def read_sumocfg(path: str | Path) -> SumoConfig:
    p = Path(path)
    try:
        root = ET.parse(p).getroot()
    except (OSError, ET.ParseError) as e:
        raise SumoFilesError(p, f"cannot read the SUMO configuration: {e}") from None
    if root.tag not in ("configuration", "sumoConfiguration"):
        raise SumoFilesError(p, f"not a SUMO configuration (root element <{root.tag}>)")
    values: dict[str, str] = {}
    for group in root:
        for opt in group:
            if "value" in opt.attrib:
                values[opt.tag] = opt.attrib["value"]
    base = Path(os.path.abspath(p)).parent
    net = values.pop("net-file", None)
    if not net:
        raise SumoFilesError(p, "names no net-file")
    routes = _split_files(values.pop("route-files", ""), base)
    adds = _split_files(values.pop("additional-files", ""), base)
    return SumoConfig(p, base / net, routes, adds, values)


# -- network ---------------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _read_net(path: str, mtime_ns: int):
    try:
        return sumolib.net.readNet(path, withInternal=False)
    except Exception as e:  # sumolib raises whatever its parser meets
        raise SumoFilesError(path, f"cannot read the SUMO network: {type(e).__name__}: {e}") from None


def read_net(path: str | Path):
    """The network (sumolib), cached while the file is unchanged."""
    p = Path(path)
    try:
        mtime = p.stat().st_mtime_ns
    except OSError as e:
        raise SumoFilesError(p, f"cannot read the SUMO network: {e.strerror or e}") from None
    return _read_net(str(p), mtime)


def _road_edges(net) -> list:
    return [e for e in net.getEdges() if e.getFunction() == "" and e.allows(ROAD_CLASS)]


@dataclass(frozen=True)
class NetworkSummary:
    """The road of a network as epgsim sees it: ``route`` (edge ids) is its x axis; ``lanes``
    and ``lane_width_m`` are those of the route's first edge (lanes added to its right later,
    an acceleration lane, are the "ramp lane" `lanes` of `epgsim.core`)."""

    route: tuple[str, ...]
    lanes: int
    lane_width_m: float
    speed_limit_mps: float
    length_m: float
    reference: np.ndarray  # (m, 2) [m] network coordinates: centre line of the rightmost lane
    entry_edges: tuple[str, ...]  # edges nobody drives into (where traffic enters)

    @property
    def frame(self) -> RouteFrame:
        return RouteFrame(self.reference, y_offset_m=0.5 * self.lane_width_m)


def _main_route(net) -> tuple[str, ...]:
    """The entry-to-exit path with the most lane-metres (sum of lanes x length), ties by ids."""
    edges = _road_edges(net)
    ok = {e.getID() for e in edges}
    entries = sorted((e for e in edges if not [i for i in e.getIncoming() if i.getID() in ok]), key=lambda e: e.getID())
    if not entries:
        entries = sorted(edges, key=lambda e: e.getID())[:1]
    best: tuple[float, tuple[str, ...]] = (-1.0, ())
    count = 0
    for start in entries:
        stack = [(start, (start.getID(),), start.getLaneNumber() * start.getLength())]
        while stack and count < MAX_PATHS:
            e, path, score = stack.pop()
            nxt = sorted((o for o in e.getOutgoing() if o.getID() in ok and o.getID() not in path), key=lambda o: o.getID())
            if not nxt:
                count += 1
                if score > best[0] + 1e-9 or (abs(score - best[0]) <= 1e-9 and path < best[1]):
                    best = (score, path)
                continue
            for o in nxt:
                stack.append((o, path + (o.getID(),), score + o.getLaneNumber() * o.getLength()))
    return best[1]


def _reference_line(net, route: tuple[str, ...]) -> np.ndarray:
    """The centre line of the route's rightmost lane, continued across edges: on each next
    edge, the lane that starts nearest to where the line is, moved sideways so that the line
    has no step (a lane added on the right, a carriageway split into parallel edges)."""
    pts = np.asarray(net.getEdge(route[0]).getLanes()[0].getShape(), float)[:, :2]
    for eid in route[1:]:
        end = pts[-1]
        lanes = net.getEdge(eid).getLanes()
        shapes = [np.asarray(ln.getShape(), float)[:, :2] for ln in lanes]
        k = int(np.argmin([np.linalg.norm(sh[0] - end) for sh in shapes]))
        sh = shapes[k]
        u = sh[1] - sh[0]
        u = u / max(np.linalg.norm(u), 1e-9)
        rel = end - sh[0]
        left = u[0] * rel[1] - u[1] * rel[0]
        if len(sh) >= 2 and abs(left) > 0.05:
            sh = offset_polyline(sh, left)
        pts = np.vstack([pts, sh])
    return pts


def summarise_network(net_file: str | Path, route: list[str] | tuple[str, ...] | None = None) -> NetworkSummary:
    """The road of ``net_file`` along ``route`` (edge ids; None: the main route, `_main_route`).
    Raises `SumoFilesError` for an unusable network or route."""
    net = read_net(net_file)
    edges = _road_edges(net)
    if not edges:
        raise SumoFilesError(net_file, "has no edge that passenger cars may use")
    if route is None:
        route = _main_route(net)
    else:
        route = tuple(route)
        for eid in route:
            if not net.hasEdge(eid):
                raise SumoFilesError(net_file, f"has no edge {eid!r} (road.route)")
        for a, b in zip(route[:-1], route[1:]):
            if net.getEdge(b) not in net.getEdge(a).getOutgoing():
                raise SumoFilesError(net_file, f"no connection from edge {a!r} to {b!r} (road.route)")
    first = net.getEdge(route[0])
    lanes = first.getLanes()
    width = float(np.mean([ln.getWidth() for ln in lanes]))
    speed = max(ln.getSpeed() for eid in route for ln in net.getEdge(eid).getLanes())
    ref = _reference_line(net, route)
    ok = {e.getID() for e in edges}
    entries = tuple(sorted(e.getID() for e in edges if not [i for i in e.getIncoming() if i.getID() in ok]))
    summary = NetworkSummary(route, len(lanes), round(width, 4), round(float(speed), 4),
                             round(RouteFrame(ref).length_m, 3), ref, entries)
    return summary


def lane_point(net, edge: str, lane: int, pos_m: float) -> tuple[float, float]:
    """Network coordinates [m] of position ``pos_m`` along lane ``lane`` (SUMO index: 0 =
    rightmost) of ``edge``."""
    ln = net.getEdge(edge).getLanes()[lane]
    x, y = sumolib.geomhelper.positionAtShapeOffset(ln.getShape(), min(max(pos_m, 0.0), ln.getLength()))[:2]
    return float(x), float(y)


def route_to(net, start: str, targets: tuple[str, ...]) -> tuple[str, ...] | None:
    """The shortest path from edge ``start`` to the first of ``targets`` it reaches (by
    ``targets``' order), or None."""
    for t in targets:
        path, _ = net.getShortestPath(net.getEdge(start), net.getEdge(t))
        if path:
            return tuple(e.getID() for e in path)
    return None
