"""The vehicles of a user's SUMO route files, and the vehicle types of additional files, made
ready for a run (`epgsim.sumo_files` reads the configuration and the network).

`read_route_files` parses them with the standard XML parser and repairs what SUMO would refuse:
  - a route with an edge repeated back to back (``8 8 30``) keeps it once;
  - two edges in a row without a connection (``8 4 30``) are joined by the network's shortest
    path between them, or the route ends before the gap when there is none;
  - a vehicle on an edge the network lacks is dropped.
Every repair is counted in `RouteFiles.notes`. Persons and containers are dropped (epgsim
simulates vehicles); flows and trips go to SUMO as they are. `RouteFiles.write` writes the
result into the run's own directory, so SUMO never reads or writes in the user's folder.

`read_vehicle_types` keeps only the ``vType``/``vTypeDistribution`` elements of additional files
(detectors and other outputs there would write files next to the user's).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from epgsim.sumo_files import SumoFilesError, lane_point, read_net

#: elements of route files that go to SUMO as they are
KEPT = ("vType", "vTypeDistribution", "route", "routeDistribution", "flow", "trip", "interval")
DROPPED = ("person", "personFlow", "container", "containerFlow")


@dataclass(frozen=True)
class RouteVehicle:
    """An explicit ``<vehicle>`` of the route files, its route repaired."""

    id: str
    depart_s: float | None  # None: not a number ("triggered", ...)
    edges: tuple[str, ...]
    depart_lane: int | None  # SUMO index (0 = rightmost); None: not a number
    depart_pos_m: float | None  # None: not a number ("base", "random", ...)
    depart_speed_mps: float | None

    def start_point(self, net) -> tuple[float, float] | None:
        """Network coordinates [m] of its departure (front bumper), when they are numbers."""
        if self.depart_lane is None or self.depart_pos_m is None:
            return None
        edge = net.getEdge(self.edges[0])
        if not 0 <= self.depart_lane < edge.getLaneNumber():
            return None
        return lane_point(net, self.edges[0], self.depart_lane, self.depart_pos_m)


@dataclass(frozen=True)
class RouteFiles:
    """Route files read and repaired: the ``<routes>`` root to write, the explicit vehicles in
    file order, and one note per kind of repair."""

    root: ET.Element
    vehicles: tuple[RouteVehicle, ...]
    notes: tuple[str, ...]

    def write(self, path: Path, without: str | None = None) -> Path:
        """Write them as one route file (minus vehicle ``without``: the one the ego takes over)."""
        root = self.root
        if without is not None:
            root = ET.Element(root.tag, root.attrib)
            root.extend(el for el in self.root if not (el.tag == "vehicle" and el.get("id") == without))
        ET.ElementTree(root).write(path, encoding="unicode")
        return path


def _number(v: str | None) -> float | None:
    try:
        return float(v) if v is not None else None
    except ValueError:
        return None


def _repair(net, edges: list[str]) -> tuple[list[str] | None, str | None]:
    """The route made drivable, and what was done (None: nothing)."""
    if any(not net.hasEdge(e) for e in edges):
        return None, "dropped: an edge the network lacks"
    out = [e for i, e in enumerate(edges) if i == 0 or e != edges[i - 1]]
    what = "repeated edge kept once" if len(out) < len(edges) else None
    fixed = [out[0]]
    for b in out[1:]:
        a = fixed[-1]
        if net.getEdge(b) in net.getEdge(a).getOutgoing():
            fixed.append(b)
            continue
        path, _ = net.getShortestPath(net.getEdge(a), net.getEdge(b))
        if path:
            fixed.extend(e.getID() for e in path[1:])
            what = "gap joined by the shortest path"
        else:
            what = "cut before a gap without a path"
            break
    return fixed, what


def read_route_files(paths: list[Path] | tuple[Path, ...], net_file: Path) -> RouteFiles:
    net = read_net(net_file)
    routes: dict[str, list[str]] = {}
    root = ET.Element("routes")
    vehicles: list[RouteVehicle] = []
    counts: dict[str, int] = {}
    for p in paths:
        try:
            top = ET.parse(p).getroot()
        except (OSError, ET.ParseError) as e:
            raise SumoFilesError(p, f"cannot read the route file: {e}") from None
        if top.tag != "routes":
            raise SumoFilesError(p, f"not a SUMO route file (root element <{top.tag}>)")
        for el in top:
            if el.tag == "route" and el.get("id"):
                routes[el.get("id")] = el.get("edges", "").split()
            if el.tag in DROPPED:
                counts[f"{el.tag} dropped (epgsim simulates vehicles)"] = counts.get(
                    f"{el.tag} dropped (epgsim simulates vehicles)", 0) + 1
                continue
            if el.tag != "vehicle":
                if el.tag in KEPT:
                    root.append(el)
                continue
            nested = el.find("route")
            edges = (nested.get("edges", "") if nested is not None else " ".join(routes.get(el.get("route", ""), []))).split()
            if not edges:
                raise SumoFilesError(p, f"vehicle {el.get('id')!r}: no route (neither a <route> in it nor a known route id)")
            fixed, what = _repair(net, edges)
            if what:
                counts[what] = counts.get(what, 0) + 1
            if fixed is None:
                continue
            v = ET.Element("vehicle", {k: x for k, x in el.attrib.items() if k != "route"})
            v.append(ET.Element("route", {"edges": " ".join(fixed)}))
            v.extend(c for c in el if c.tag != "route")
            root.append(v)
            lane = _number(el.get("departLane"))
            vehicles.append(RouteVehicle(el.get("id", ""), _number(el.get("depart")), tuple(fixed),
                                         None if lane is None else int(lane), _number(el.get("departPos")),
                                         _number(el.get("departSpeed"))))
    notes = tuple(f"{n} vehicle{'s' if n != 1 else ''}: {what}" if "dropped (" not in what else f"{n} {what}"
                  for what, n in sorted(counts.items()))
    return RouteFiles(root, tuple(vehicles), notes)


def read_vehicle_types(paths: list[Path] | tuple[Path, ...]) -> tuple[ET.Element, int]:
    """The ``vType``/``vTypeDistribution`` elements of additional files as one ``<additional>``
    root, and how many other elements were left out."""
    root = ET.Element("additional")
    left_out = 0
    for p in paths:
        try:
            top = ET.parse(p).getroot()
        except (OSError, ET.ParseError) as e:
            raise SumoFilesError(p, f"cannot read the additional file: {e}") from None
        for el in top:
            if el.tag in ("vType", "vTypeDistribution"):
                root.append(el)
            else:
                left_out += 1
    return root, left_out
