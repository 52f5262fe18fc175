"""SUMO files as scenarios: what loading a ``road.type: sumo_net`` scenario resolves, and the
scenario built around a SUMO configuration given on the command line (``epgsim run X.sumocfg``).

`resolve_sumo_net` works on the scenario's mapping before it is validated: it makes the file
paths absolute (relative ones count from the scenario file's folder), reads a ``road.sumocfg``,
takes the road's lanes, length, lane width and speed limit from the network along its
reference route (`epgsim.sumo_files.summarise_network`), reads and repairs the route files
(`epgsim.sumo_routes`), and resolves ``ego.take_over: auto`` to a vehicle id. Every problem is a
``field.path: message`` line; every choice and repair the user should know of is a note.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from epgsim.sumo_files import SumoFilesError, read_net, read_sumocfg, summarise_network
from epgsim.sumo_routes import read_route_files

#: the configuration's settings that epgsim honours: the ``traffic`` field each sets (inside
#: ``traffic.behaviour`` or ``traffic`` itself), and the value's lower bound
HONOURED = {"lanechange.duration": ("behaviour", "lane_change_duration_s", 0.0),
            "time-to-teleport": (None, "teleport_after_s", -1.0)}
#: why epgsim replaces the configuration's other settings that change a simulation
REPLACED = {"step-length": "epgsim steps SUMO at 0.2 s (the ego is driven and recorded at 5 Hz)",
            "begin": "epgsim starts at 0 s", "end": "epgsim runs for the scenario's duration_s",
            "seed": "epgsim seeds SUMO with the scenario's seed"}
#: the derived road fields and the summary's attribute of each
DERIVED = {"lanes": "lanes", "length_m": "length_m", "lane_width_m": "lane_width_m", "speed_limit_mps": "speed_limit_mps"}
#: a scenario built around a configuration runs this long at most [s] ...
CFG_MAX_DURATION_S = 60.0
#: ... and at least this long (3 s of history and one 5 s plan: one decision)
CFG_MIN_DURATION_S = 8.0


def _is_str_list(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def _abs(base: Path, p: str) -> str:
    return os.path.abspath(base / p)


def resolve_sumo_net(data: dict, base_dir: Path) -> tuple[dict, list[str], list[str]]:
    """The mapping with a ``sumo_net`` road resolved (module docstring), its errors and notes.
    Fields of the wrong type are left for validation to report."""
    road = dict(data.get("road") or {})
    errs: list[str] = []
    notes: list[str] = []
    if not all(road.get(k) is None or isinstance(road.get(k), str) for k in ("net_file", "sumocfg")) or not all(
            road.get(k) is None or _is_str_list(road.get(k)) for k in ("route_files", "additional_files", "route")):
        return data, errs, notes
    traffic = dict(data.get("traffic") or {}) if isinstance(data.get("traffic", {}), dict) else None
    if road.get("sumocfg"):
        try:
            cfg = read_sumocfg(_abs(base_dir, road["sumocfg"]))
        except SumoFilesError as e:
            return data, [f"road.sumocfg: {e.message} ({e.path})"], notes
        named = {"net_file": str(cfg.net_file), "route_files": [str(p) for p in cfg.route_files] or None,
                 "additional_files": [str(p) for p in cfg.additional_files] or None}
        for k, v in named.items():  # set: only as the configuration has it (a resolved scenario's record)
            if road.get(k) is not None and road[k] != v:
                return data, [f"road.{k}: the configuration road.sumocfg names the files; leave road.{k} unset"], notes
        road.update(named, sumocfg=os.path.abspath(cfg.path))
        if traffic is not None:
            notes += _honour(cfg.settings, traffic, cfg.path.name)
    elif not road.get("net_file"):
        return data, ["road.net_file: required with road.type 'sumo_net' (or road.sumocfg)"], notes
    else:
        road["net_file"] = _abs(base_dir, road["net_file"])
        for k in ("route_files", "additional_files"):
            if road.get(k):
                road[k] = [_abs(base_dir, p) for p in road[k]]
    for k in ("net_file", "route_files", "additional_files"):
        for p in [road[k]] if isinstance(road.get(k), str) else road.get(k) or []:
            if not Path(p).is_file():
                errs.append(f"road.{k}: no such file {p}")
    if errs:
        return data, errs, notes
    try:
        summary = summarise_network(road["net_file"], road.get("route"))
    except SumoFilesError as e:
        field = "road.route" if "(road.route)" in e.message else "road.net_file"
        return data, [f"{field}: {e.message.replace(' (road.route)', '')} ({e.path})"], notes
    if summary.lanes > 8:
        return data, [f"road.net_file: the route's first edge {summary.route[0]!r} has {summary.lanes} lanes; "
                      "epgsim handles at most 8"], notes
    for key, attr in DERIVED.items():
        value = getattr(summary, attr)
        if key in road and not (isinstance(road[key], (int, float)) and math.isclose(road[key], value, abs_tol=1e-6)):
            errs.append(f"road.{key}: taken from the network with road.type 'sumo_net' ({value:g}); leave it unset")
        road[key] = value
    road["route"] = list(summary.route)
    data = {**data, "road": road}
    files = None
    if road.get("route_files"):
        try:
            files = read_route_files([Path(p) for p in road["route_files"]], Path(road["net_file"]))
        except SumoFilesError as e:
            return data, errs + [f"road.route_files: {e.message} ({e.path})"], notes
        notes += [f"route files: {n}" for n in files.notes]
    if traffic is not None:
        source = traffic.get("source") or ("files" if files is not None else "epgsim")
        if source in ("files", "both") and files is None:
            errs.append(f"traffic.source: {source!r} needs road.route_files (or a road.sumocfg that names them)")
        traffic["source"] = source
        data["traffic"] = traffic
        ego = data.get("ego") or {}
        if isinstance(ego, dict) and isinstance(ego.get("take_over"), str):
            ego = dict(ego)
            errs += _take_over(ego, files, summary, road["net_file"], notes)
            data["ego"] = ego
    return data, errs, notes


def _honour(settings: dict[str, str], traffic: dict, cfg_name: str) -> list[str]:
    notes, unused = [], []
    for key, value in sorted(settings.items()):
        if key in HONOURED:
            try:
                v = float(value)
            except ValueError:
                unused.append(key)
                continue
            section, field, lo = HONOURED[key]
            if section is not None:  # a copy: the caller's mapping is not changed
                if not isinstance(traffic.get(section, {}), dict):
                    continue  # a malformed section: validation reports it
                traffic[section] = dict(traffic.get(section, {}))
            target = traffic if section is None else traffic[section]
            if field in target:
                notes.append(f"{cfg_name}: {key} {value} not used: the scenario sets {field}")
            else:
                target[field] = max(v, lo)
                notes.append(f"{cfg_name}: {key} {value} honoured")
        elif key == "begin" and value.strip() in ("0", "0.0", "0.00"):
            continue
        elif key in REPLACED:
            notes.append(f"{cfg_name}: {key} {value} replaced: {REPLACED[key]}")
        elif key.endswith("output") or key.endswith("-output") or "output" in key:
            notes.append(f"{cfg_name}: {key} not written: epgsim writes its own outputs, never in the configuration's folder")
        else:
            unused.append(key)
    if unused:
        notes.append(f"{cfg_name}: settings not used: {', '.join(unused)}")
    return notes


def _take_over(ego: dict, files, summary, net_file: str, notes: list[str]) -> list[str]:
    """Resolve ``ego.take_over`` in place; its errors."""
    if files is None:
        return ["ego.take_over: needs route files (road.route_files or a road.sumocfg that names them)"]
    for k, unset in (("lane", 2), ("start_x_m", None), ("speed_mps", None)):
        if ego.get(k, unset) != unset:
            return [f"ego.{k}: not used with ego.take_over (the ego starts where the vehicle is); leave it unset"]
    vid = ego["take_over"]
    if vid == "auto":
        chosen = auto_take_over(files, summary, net_file)
        if chosen is None:
            return ["ego.take_over: 'auto' found no vehicle with a numeric departure lane and position on the road"]
        ego["take_over"] = chosen
        notes.append(f"ego: takes over vehicle {chosen!r} (of the first to depart with {CFG_MIN_DURATION_S:g} s of road "
                     "ahead, the one nearest the road's middle)")
        return []
    if vid not in {v.id for v in files.vehicles}:
        ids = ", ".join(repr(v.id) for v in files.vehicles[:8]) + (", ..." if len(files.vehicles) > 8 else "")
        return [f"ego.take_over: no vehicle {vid!r} in the route files (they have {ids or 'none'})"]
    return []


def auto_take_over(files, summary, net_file: str) -> str | None:
    """Of the vehicles that depart first, the one whose start is nearest the middle of the road
    (x = length / 2 in the world frame) among those with road for `CFG_MIN_DURATION_S` ahead at
    their departure speed; if none has, the one with the most time ahead. Ties by id."""
    net = read_net(net_file)
    frame = summary.frame
    timed = [v for v in files.vehicles if v.depart_s is not None]
    if not timed:
        return None
    first = min(v.depart_s for v in timed)
    best = None
    for v in sorted(timed, key=lambda v: v.id):
        if v.depart_s > first + 1e-9:
            continue
        p = v.start_point(net)
        if p is None:
            continue
        x = float(frame.to_world([p])[0, 0])
        if not 0.0 <= x <= summary.length_m:
            continue
        ahead_s = (summary.length_m - 10.0 - x) / max(v.depart_speed_mps or 0.0, 5.0)
        key = (0.0, abs(x - summary.length_m / 2.0)) if ahead_s >= CFG_MIN_DURATION_S else (1.0, -ahead_s)
        if best is None or key < best[0]:
            best = (key, v.id)
    return None if best is None else best[1]


def take_over_start(scenario) -> tuple[float, float] | None:
    """Where along the road [m] and how fast [m/s] the taken-over vehicle starts, or None."""
    road = scenario.road
    files = read_route_files([Path(p) for p in road.route_files or []], Path(road.net_file))
    v = next((v for v in files.vehicles if v.id == scenario.ego.take_over), None)
    if v is None:
        return None
    p = v.start_point(read_net(road.net_file))
    if p is None:
        return None
    x = float(summarise_network(road.net_file, road.route).frame.to_world([p])[0, 0])
    return x, v.depart_speed_mps or 0.0


def scenario_name(path: Path) -> str:
    stem = path.name
    for suffix in (".sumocfg", ".sumo.cfg", ".cfg"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", stem).lstrip("._-") or "sumocfg"
    return name[:80]


def sumocfg_scenario(path: Path) -> dict:
    """The scenario (a mapping) built around a SUMO configuration (docs/sumo_files.md): backend
    sumo, its network and route files, the route files' vehicles only (`traffic.source: files`),
    no warm-up, the ego taking over a vehicle (`ego.take_over: auto`); ``duration_s`` is filled in
    by `epgsim.scenario.load_scenario` from where the ego starts."""
    return {"name": scenario_name(path), "backend": "sumo",
            "road": {"type": "sumo_net", "sumocfg": os.path.abspath(path)},
            "traffic": {"warmup_s": 0.0, "source": "files"}, "ego": {"take_over": "auto"}}


def cfg_duration_s(start_x_m: float, speed_mps: float, length_m: float) -> float:
    """A configuration's run: until the ego, at its starting speed, is 10 m before the road's
    end, within [`CFG_MIN_DURATION_S`, `CFG_MAX_DURATION_S`], on the 0.2 s grid."""
    t = (length_m - 10.0 - start_x_m) / max(speed_mps, 5.0)
    return round(min(max(t, CFG_MIN_DURATION_S), CFG_MAX_DURATION_S) * 5.0) / 5.0


def is_sumocfg(path: str | Path) -> bool:
    return str(path).endswith((".sumocfg", ".sumo.cfg"))
