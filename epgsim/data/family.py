"""Drawing an episode's scenario from a scenario family (the ``family`` section, `epgsim.scenario_family`).

`draw_scenario(s, seed)` is deterministic in the family and the seed: it draws every
variation in order from ``default_rng([seed, FAMILY_STREAM])``, writes the values into the base
scenario's mapping, makes the few dependent fields fit the drawn road, and validates the result
as a scenario file would be. A draw that does not validate (a `sumo_net` road drawn with the
highway-env backend, say) is drawn again, up to `MAX_ATTEMPTS` times, then it is an error naming
the family. The drawn scenario has no family and the base's name.

Dependent fields that follow the drawn road:
  - ``road.type`` drawn as `straight` drops the ramp; `onramp` without one gets the default ramp;
  - an explicit ``traffic.demand_vph_per_lane`` whose length no longer fits ``road.lanes`` is
    dropped (the preset then gives every lane its demand);
  - ``ego.lane`` is clamped to the drawn lanes; ``ego.start_x_m`` to 100 m before the road's end;
  - a ramp or bottleneck beyond a drawn (shorter) road is dropped.
"""

from __future__ import annotations

import copy

import numpy as np

from epgsim.errors import UserError
from epgsim.scenario import Scenario, ScenarioError, parse_scenario

FAMILY_STREAM = 0xFA3117
MAX_ATTEMPTS = 50


def _set(data: dict, path: str, value) -> None:
    *parents, last = path.split(".")
    node = data
    for p in parents:
        if not isinstance(node.get(p), dict):
            node[p] = {}
        node = node[p]
    node[last] = copy.deepcopy(value)


def _fit(data: dict) -> None:
    """The dependent fields made to fit the drawn road (module docstring)."""
    road, traffic, ego = data["road"], data["traffic"], data["ego"]
    if road.get("type") == "straight":
        road["ramp"] = None
    elif road.get("type") == "onramp" and not road.get("ramp"):
        road["ramp"] = {}
    if road.get("type") != "sumo_net":
        lanes, length = road.get("lanes", 5), road.get("length_m", 2000.0)
        d = traffic.get("demand_vph_per_lane")
        if d is not None and len(d) != lanes:
            traffic["demand_vph_per_lane"] = None
        ego["lane"] = min(ego.get("lane", 2), lanes - 1)
        if ego.get("start_x_m") is not None:
            ego["start_x_m"] = min(ego["start_x_m"], length - 101.0)
        ramp = road.get("ramp")
        if ramp:
            end = ramp.get("merge_x_m", 400.0) + ramp.get("accel_lane_length_m", 150.0)
            if end >= length - 50:
                road["ramp"], road["type"] = None, "straight"
        b = road.get("bottleneck")
        if b and b.get("start_x_m", 0.0) + b.get("length_m", 200.0) > length:
            road["bottleneck"] = None


def draw_values(s: Scenario, seed: int, attempt: int) -> dict:
    """The values attempt ``attempt`` of episode seed ``seed`` draws, by field."""
    rng = np.random.default_rng([seed, FAMILY_STREAM, attempt])
    return {v.field: v.draw(rng) for v in s.family or ()}


def draw_scenario(s: Scenario, seed: int) -> tuple[Scenario, dict]:
    """The scenario episode ``seed`` plays, and the values drawn for it (by field). A scenario
    without a family is returned as it is."""
    if not s.family:
        return s, {}
    base = s.model_dump(mode="json")
    base["family"] = None
    where = (s.source_dir / f"{s.name}.yaml") if s.source_dir is not None else f"<family {s.name}>"
    last: list[str] = []
    for attempt in range(MAX_ATTEMPTS):
        values = draw_values(s, seed, attempt)
        data = copy.deepcopy(base)
        for field, value in values.items():
            _set(data, field, value)
        _fit(data)
        if data["road"].get("type") == "sumo_net":  # a user's network: its road fields are its own
            for k in ("lanes", "length_m", "lane_width_m", "speed_limit_mps", "route"):
                if k not in (values.get("road") or {}) and f"road.{k}" not in values:
                    data["road"].pop(k, None)
        try:
            drawn = parse_scenario(data, where)
        except ScenarioError as e:
            last = e.errors
            continue
        drawn._source_dir = s.source_dir
        return drawn, values
    raise UserError(f"{where}: family: no valid scenario in {MAX_ATTEMPTS} draws for episode seed {seed}; the last "
                    f"draw's errors: {'; '.join(last[:3])}")
