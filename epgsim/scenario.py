"""Scenario files: the YAML schema (pydantic), loading, and error messages with field paths.

Every length is in metres, speed in m/s, acceleration in m/s^2, time in seconds, flow in
vehicles per hour; the unit is in the field name (``_m``, ``_mps``, ``_mps2``, ``_s``, ``_vph``).
Unknown keys are rejected. Lanes are numbered from the LEFT, 0 = leftmost (see `epgsim.sim.base`).

Every field carries a ``description``: `epgsim.scenario_doc` renders them, with types, units and
defaults, into docs/scenarios.md (``python -m epgsim.scenario_doc > docs/scenarios.md``).
Descriptions are schema metadata only: they are not part of `Scenario.model_dump` and so never
enter `Scenario.content_hash`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_serializer,
)

from epgsim.core import NEIGHBOUR_LONGITUDINAL_M
from epgsim.inputs import InputError, format_validation_error, json_ready, load_yaml  # noqa: F401 (re-exported)
from epgsim.scenario_family import Variation
from epgsim.scenario_world import (  # noqa: F401 (re-exported: the schema's names live in epgsim.scenario)
    PRESET_DEMAND_VPH,
    Behaviour,
    Bottleneck,
    Bounds,
    Comfort,
    Ego,
    Mix,
    Ramp,
    Range,
    Road,
    Traffic,
    _Model,
    _ordered,
    _pair,
)


class ScenarioError(Exception):
    """A scenario file that cannot be used; ``errors`` are ``"field.path: message"`` lines."""

    def __init__(self, path: str | Path, errors: list[str]):
        self.path = str(path)
        self.errors = errors
        super().__init__("\n".join(f"{self.path}: {e}" for e in errors))


class Sampling(_Model):
    """The predictor's time grid; fixed by the shipped predictor, so each key has one allowed value."""

    rate_hz: Literal[5] = Field(5, description="Sample rate of the windows the predictor sees, in hertz.")
    history_s: Literal[3.0] = Field(3.0, description="History given to the predictor, in seconds.")
    horizon_s: Literal[5.0] = Field(5.0, description="Prediction horizon (and plan length), in seconds.")


class Neighbourhood(_Model):
    """Which vehicles around the ego the predictor forecasts (`epgsim.data.windows.neighbours`)."""

    longitudinal_m: Range(1.0, 300.0) = Field(
        NEIGHBOUR_LONGITUDINAL_M, description="Vehicles at most this far ahead of or behind the ego (centre to centre), in "
        "metres (27.43 m = 90 ft) ...")
    adjacent_lanes: Range(0, 3, int) = Field(
        1, description="... and at most this many lanes left or right of the ego's lane.")


#: the plan kinds, and the sign of each one's acceleration: +1 speeds up, -1 slows down, 0 holds
#: the speed (`planners.library.KINDS` has their defaults)
KIND_SIGN = {"keep": 0, "accelerate": 1, "decelerate": -1, "change_left": 0, "change_right": 0,
             "decelerate_left": -1, "decelerate_right": -1, "accelerate_left": 1, "accelerate_right": 1}
PLAN_KINDS = tuple(KIND_SIGN)


class PlanSpec(_Model):
    """One candidate plan of the plan library (`planners.library.Plan`)."""

    name: str = Field(min_length=1, description="The plan's name in the outputs; unique within `plans`.")
    kind: Literal[PLAN_KINDS] = Field(  # type: ignore[valid-type]
        description="What the plan does for 5 s: keep the lane at constant speed, accelerate, decelerate, "
        "change one lane left or right, or combine a speed change with a lane change.")
    accel_mps2: Range(-6.0, 4.0) | None = Field(
        None, description="The plan's constant acceleration, in metres per second squared (negative brakes); "
        "unset: the kind's default (`planners.library.KINDS`: accelerate 1.0, decelerate -2.0, "
        "decelerate_left/right -1.5, accelerate_left/right 1.0, otherwise 0).")
    lane_change_s: Range(1.0, 8.0) = Field(
        3.0, description="Duration of the plan's lane change, in seconds (kinds that change lanes).")
    target_speed_mps: Range(0.0, 45.0) | None = Field(
        None, description="The speed the plan's acceleration stops at, in metres per second: it accelerates "
        "(or brakes) at `accel_mps2` until it reaches this speed, then holds it. Unset: a plan that speeds up "
        "stops at `road.speed_limit_mps`, one that slows down brakes for all 5 s. A plan that speeds up with a "
        "target below the ego's speed (or slows down with one above it) holds its speed; not allowed on the "
        "kinds that hold their speed.")

    @field_validator("target_speed_mps")
    @classmethod
    def _target_needs_speed_change(cls, v: float | None, info: ValidationInfo) -> float | None:
        kind = info.data.get("kind")
        if v is not None and kind in KIND_SIGN and KIND_SIGN[kind] == 0:
            raise ValueError(f"kind {kind!r} holds its speed, so a target speed does nothing (leave it unset, "
                             "or use a kind that speeds up or slows down)")
        return v

    @model_serializer(mode="wrap")
    def _dump(self, handler):
        # unset, the target is left out: the scenarios written before it existed keep their
        # `Scenario.content_hash` (and the datasets made from them stay resumable)
        out = handler(self)
        if isinstance(out, dict) and out.get("target_speed_mps") is None:
            out.pop("target_speed_mps", None)
        return out


def _default_plans() -> list[PlanSpec]:
    return [PlanSpec(name=k, kind=k) for k in ("keep", "accelerate", "decelerate", "change_left",
                                                 "change_right", "decelerate_left")]


class Generation(_Model):
    """Training-data generation (`epgsim generate` only)."""

    planned_share: Range(0.0, 1.0) = Field(
        0.5, description="Share of the ego's decision segments that follow a drawn plan (the rest: natural "
        "driving), a fraction.")
    decision_period_s: Range(1.0, 20.0) = Field(
        5.0, description="A new plan (or natural driving) every this many seconds.")
    branches_per_decision: Range(0, 5, int) = Field(
        1, description="Counterfactual branches played at each decision: the same history with another "
        "ego future.")
    branch_plans: Literal["drawn", "library"] = Field(
        "drawn", description="What the branches play: `drawn` plans (random kind, magnitude and timing, "
        "capped by IDM, lane changes only into gaps), or `library`: every plan of `plans`, realised "
        "exactly as the closed loop realises its candidates (executed lane changes; "
        "`branches_per_decision` ignored).")
    other_egos_radius_m: Range(0.0, 500.0) = Field(
        60.0, description="Other vehicles this close to the ego, in metres, also serve as egos (natural "
        "windows); 0: none.")
    other_egos_stride_s: Range(0.2, 10.0) = Field(
        1.0, description="... one window of each such vehicle every this many seconds.")
    vary_traffic: bool = Field(
        True, description="Draw the demand (x U(0.8, 1.1)), the bottleneck's speed (U(5, 12) m/s) and the "
        "drivers' imperfection anew for each episode.")
    imperfection_range: Annotated[tuple[Range(0.0, 1.0), Range(0.0, 1.0)], BeforeValidator(_pair),
                                  AfterValidator(_ordered)] = Field(
        (0.3, 0.8), description="[lo, hi]: with `vary_traffic`, each episode's driver imperfection (SUMO "
        "sigma) is drawn from U(lo, hi); an error when set with `vary_traffic` false (which draws "
        "nothing). The default (0.3, 0.8) predates the default scenario's tuning to US-101 "
        "(imperfection 1.0), which it never reaches.")


class Scoring(_Model):
    """The plan score of the closed loop (`epgsim.evaluate.scoring`)."""

    ttc_soft_s: Range(1.0, 10.0) | None = Field(
        None, description="Unset: C_ttc is 1 whenever the 0.95 s time-to-collision bound holds; else a soft "
        "margin in seconds: C_ttc rises from 0 at the bound to 1 at this TTC, so plans that come close lose "
        "score (the violation itself, and what is reported, stays nuPlan's 0.95 s).")
    braking_check: bool = Field(
        True, description="The braking-leader check (`epgsim.evaluate.braking`): on the predicted futures "
        "that the selectors score, the agents ahead that are braking are held to no more than their "
        "constant-deceleration extrapolation. On by default since 2026-12-14 (adopted by a rule fixed in "
        "advance, on held-out seeds: results/benchmarks/braking_check/).")
    entrant_check: bool = Field(
        False, description="The far-lane entrant check (`epgsim.evaluate.entrants`): each lane change is also "
        "scored against hypothetical copies of the vehicles beyond its target lane changing into it now.")


class Predictor(_Model):
    """The trajectory predictor of the closed loop."""

    checkpoint: str = Field("default", description="The predictor's checkpoint: `default` (the shipped one), "
                            "`family` (the shipped one fine-tuned on a family of roads: better on free flow and "
                            "highway-env, results/benchmarks/accuracy_matrix.md) or a path to a checkpoint file "
                            "(relative to the working directory); `epgsim validate` loads it.")


class Output(_Model):
    """Where results go."""

    dir: str = Field("results/runs", description="The folder the commands write their results into: one "
                     "subfolder per run, named after the scenario's `name` and the time.")


class Scenario(_Model):
    """A scenario file (`load_scenario`)."""

    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$",
                      description="The scenario's name: it names the output folders, so it is a plain file "
                      "name: letters, digits, `_`, `-` and `.`, starting with a letter or digit, at most 80 "
                      "characters.")
    seed: Range(0, 2**31 - 1, int) = Field(0, description="The seed that fixes everything random in a run.")
    duration_s: Range(1.0, 3600.0) = Field(60.0, description="Simulated time after the warm-up, in seconds.")
    backend: Literal["sumo", "highway_env"] = Field(
        description="The traffic simulator: `sumo` (SUMO: Krauss car following, LC2013 lane changes) or "
        "`highway_env` (highway-env: IDM and MOBIL).")
    road: Road = Field(Road(), description="The road.")
    traffic: Traffic = Field(Traffic(), description="The other vehicles.")
    ego: Ego = Field(Ego(), description="The controlled vehicle.")
    sampling: Sampling = Field(Sampling(), description="The predictor's time grid (fixed).")
    neighbourhood: Neighbourhood = Field(Neighbourhood(), description="The vehicles the predictor forecasts.")
    plans: list[PlanSpec] = Field(
        default_factory=_default_plans, description="The candidate plans of the default planner (the plan "
        "library); at least one, with distinct names.")
    planner: str | None = Field(
        None, description="A user planner as `module:Class` (`planners.base.Planner`), constructed with the "
        "scenario. The module is looked up first relative to the directory of the scenario file, so no "
        "PYTHONPATH is needed: `module.py` beside it, or a dotted path such as `pkg.mod` for `pkg/mod.py`; "
        "then as a normal import (`planners.library`, an installed module). Unset: the plan library with "
        "`plans`. A scenario that names a planner runs its code (on `epgsim validate` too, which imports "
        "and constructs it): use only scenarios whose planner you trust.")
    generation: Generation = Field(Generation(), description="Training-data generation (`epgsim generate` only).")
    predictor: Predictor = Field(Predictor(), description="The trajectory predictor.")
    scoring: Scoring = Field(Scoring(), description="The plan score's options.")
    output: Output = Field(Output(), description="Where results go.")
    family: list[Variation] | None = Field(
        None, description="`epgsim generate` only: a scenario family. Each episode draws these fields anew from its "
        "seed (`epgsim.data.family`, docs/families.md); the rest of the file is every drawn scenario's base. Other "
        "commands run the base.")

    #: the directory of the file the scenario was loaded from (`load_scenario`); not content: it
    #: is in neither `model_dump` nor `content_hash`
    _source_dir: Path | None = PrivateAttr(None)

    @property
    def source_dir(self) -> Path | None:
        """The absolute directory of the scenario's file; None when not loaded from a file."""
        return self._source_dir

    @property
    def ego_start_x_m(self) -> float:
        return self.ego.start_x_m if self.ego.start_x_m is not None else 0.4 * self.road.length_m

    #: what loading did that the user should know (a SUMO configuration's settings replaced,
    #: routes repaired); not content
    _notes: tuple[str, ...] = PrivateAttr(())

    @property
    def notes(self) -> tuple[str, ...]:
        """Lines for the terminal about what loading changed or chose (`epgsim.scenario_sumo`)."""
        return self._notes

    def content_hash(self) -> str:
        """sha256 of the validated content (defaults filled in), independent of formatting; a
        SUMO file counts by its content (sha256), not its path."""
        content = self.model_dump(mode="json")
        for key in _ADDED_LATER_TOP:
            if content[key] is None:
                del content[key]
        for section, key in _ADDED_LATER:  # at their defaults, left out: older datasets keep their hashes
            if content[section][key] == type(self).model_fields[section].default.model_dump(mode="json")[key]:
                del content[section][key]
        road = content["road"]
        for key in ("net_file", "sumocfg"):
            if road.get(key):
                road[key] = _file_digest(road[key])
        for key in ("route_files", "additional_files"):
            if road.get(key):
                road[key] = [_file_digest(f) for f in road[key]]
        if self.scoring == Scoring():  # added after datasets existed: at its default it is left
            del content["scoring"]  # out, so they keep their hashes (scoring changes no data)
        if self.generation.imperfection_range == Generation().imperfection_range:
            del content["generation"]["imperfection_range"]  # the same: added after datasets existed
        text = json.dumps(content, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


#: fields added after datasets existed: left out of `Scenario.content_hash` at their defaults
_ADDED_LATER = (("road", "net_file"), ("road", "route_files"), ("road", "additional_files"), ("road", "sumocfg"),
                ("road", "route"), ("road", "entry_demand_vph"), ("traffic", "source"),
                ("traffic", "teleport_after_s"), ("ego", "take_over"))
#: top-level fields added after datasets existed: left out of the hash at their defaults
_ADDED_LATER_TOP = ("family",)


def _file_digest(path: str) -> str:
    try:
        return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return path


def _kind_contradiction(p: PlanSpec) -> str | None:
    """Why plan ``p``'s acceleration contradicts its kind, or None: a plan does what its name
    says (`keep` is the reference of every plan effect, so it holds its speed)."""
    a, sign = p.accel_mps2, KIND_SIGN[p.kind]
    if a is None:
        return None
    if sign == 0 and a != 0:
        return f"{a:g} m/s^2 contradicts kind {p.kind!r}, which holds its speed (leave it unset or 0)"
    if sign * a <= 0 and sign != 0:
        want = "positive" if sign > 0 else "negative"
        return f"{a:g} m/s^2 contradicts kind {p.kind!r}: must be {want}"
    return None


#: the files a ``sumo_net`` road may name, and the keys of the generated roads it may not set
_SUMO_FILES = ("net_file", "route_files", "additional_files", "sumocfg", "route")


def _road_checks(s: Scenario) -> list[str]:
    """The road against its type, and the ego on it."""
    road, ego, errs = s.road, s.ego, []
    if road.type == "sumo_net":
        if s.backend != "sumo":
            errs.append("backend: road.type 'sumo_net' (a SUMO network) runs on backend 'sumo'")
        errs += [f"road.{k}: not used with road.type 'sumo_net' (the network has its own)"
                 for k in ("ramp", "bottleneck") if getattr(road, k) is not None]
        if ego.take_over is None and not 0.0 <= s.ego_start_x_m <= road.length_m - 10.0:
            errs.append(f"ego.start_x_m: must lie on the road's route, 0 to {road.length_m - 10.0:g} m "
                        f"(10 m before its end at {road.length_m:g} m)")
    else:
        errs += [f"road.{k}: only with road.type 'sumo_net'" for k in _SUMO_FILES if getattr(road, k) is not None]
        errs += ["traffic.source: only with road.type 'sumo_net'"] if s.traffic.source is not None else []
        errs += ["ego.take_over: only with road.type 'sumo_net'"] if ego.take_over is not None else []
        if road.length_m < 200.0:
            errs.append("road.length_m: must be in [200, 20000] on a generated road")
        if s.ego_start_x_m >= road.length_m - 100:
            errs.append("ego.start_x_m: must be at least 100 m before the end of the road")
    if ego.speed_mps is not None and ego.speed_mps > road.speed_limit_mps + 1e-9:
        errs.append(f"ego.speed_mps: {ego.speed_mps:g} m/s is above the road's speed limit "
                    f"({road.speed_limit_mps:g} m/s, road.speed_limit_mps): the ego could not be inserted at it")
    return errs


def _cross_checks(s: Scenario) -> list[str]:
    errs = []
    mix = s.traffic.mix
    total = mix.car + mix.truck + mix.motorcycle
    if abs(total - 1.0) > 1e-6:
        errs.append(f"traffic.mix: shares must sum to 1 (got {total:g})")
    if s.ego.lane >= s.road.lanes and s.ego.take_over is None:
        errs.append(f"ego.lane: must be in [0, {s.road.lanes - 1}] for {s.road.lanes} lanes")
    d = s.traffic.demand_vph_per_lane
    if d is not None and len(d) != s.road.lanes:
        errs.append(f"traffic.demand_vph_per_lane: needs {s.road.lanes} values (one per lane), got {len(d)}")
    if s.road.type == "onramp" and s.road.ramp is None:
        errs.append("road.ramp: required when road.type is 'onramp'")
    if s.road.type == "straight" and s.road.ramp is not None:
        errs.append("road.ramp: only allowed when road.type is 'onramp'")
    if s.road.ramp is not None and s.road.ramp.merge_x_m + s.road.ramp.accel_lane_length_m >= s.road.length_m - 50:
        errs.append("road.ramp.merge_x_m: the acceleration lane must end at least 50 m before road.length_m")
    errs += _road_checks(s)
    b = s.road.bottleneck
    if b is not None and b.start_x_m >= s.road.length_m:
        errs.append("road.bottleneck.start_x_m: must lie on the road")
    elif b is not None and b.start_x_m + b.length_m > s.road.length_m:
        errs.append(f"road.bottleneck.length_m: the slow zone ends at {b.start_x_m + b.length_m:g} m, beyond the "
                    f"road's end at {s.road.length_m:g} m")
    names = [p.name for p in s.plans]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        errs.append(f"plans: duplicate plan names {dup}")
    if not s.plans:
        errs.append("plans: at least one plan is needed")
    elif s.planner is None and "keep" not in names:
        errs.append("plans: the plan library needs a plan named 'keep' (the reference of every plan effect)")
    for i, p in enumerate(s.plans):
        err = _kind_contradiction(p)
        if err:
            errs.append(f"plans[{i}].accel_mps2: {err}")
    if s.planner is not None and ":" not in s.planner:
        errs.append("planner: must be 'module:Class'")
    g = s.generation
    if not g.vary_traffic and g.imperfection_range != Generation().imperfection_range:
        errs.append("generation.imperfection_range: used only when generation.vary_traffic is true "
                    "(with it false, the drivers' imperfection is traffic.behaviour.imperfection)")
    return errs


def _base_dir(path: str | Path) -> Path:
    p = Path(path)
    return Path(os.path.abspath(p)).parent if p.name and not str(p).startswith("<") else Path.cwd()


def parse_scenario(data: object, path: str | Path = "<scenario>") -> Scenario:
    """Validate a mapping; raises `ScenarioError` with every problem found. A ``sumo_net`` road
    is resolved first (`epgsim.scenario_sumo`; relative file paths count from ``path``'s folder)."""
    if not isinstance(data, dict):
        raise ScenarioError(path, ["(top level): must be a mapping of keys to values"])
    notes: list[str] = []
    if isinstance(data.get("road"), dict) and data["road"].get("type") == "sumo_net":
        from epgsim.scenario_sumo import resolve_sumo_net

        data, errs, notes = resolve_sumo_net(data, _base_dir(path))
        if errs:
            raise ScenarioError(path, errs)
    try:
        # strict types as JSON has them: no bool or string for a number, no number for a string;
        # a YAML value JSON has no type for (a date) goes in as its text, for the field to reject
        s = Scenario.model_validate_json(json.dumps(json_ready(data)), strict=True)
    except ValidationError as e:
        raise ScenarioError(path, [format_validation_error(err) for err in e.errors()]) from None
    errs = _cross_checks(s)
    if errs:
        raise ScenarioError(path, errs)
    s._notes = tuple(notes)
    return s


def load_scenario(path: str | Path, overrides: dict | None = None) -> Scenario:
    """Read and validate a scenario file, or build the scenario around a SUMO configuration
    (``.sumocfg``, ``.sumo.cfg``: `epgsim.scenario_sumo.sumocfg_scenario`); ``overrides`` are
    merged into the top level. The result remembers the file's directory (`Scenario.source_dir`:
    where `planner` modules are found)."""
    p = Path(path)
    from epgsim.scenario_sumo import is_sumocfg

    if is_sumocfg(p):
        return _load_sumocfg(p, overrides)
    try:
        data = load_yaml(p)
    except InputError as e:
        raise ScenarioError(p, [f"(file): {e.message}"]) from None
    if overrides and isinstance(data, dict):
        data = {**data, **overrides}
    s = parse_scenario(data, p)
    s._source_dir = Path(os.path.abspath(p)).parent  # absolute, symlinks kept: where the user put the file
    return s


def _load_sumocfg(p: Path, overrides: dict | None) -> Scenario:
    from epgsim.scenario_sumo import cfg_duration_s, sumocfg_scenario, take_over_start

    if not p.is_file():
        raise ScenarioError(p, ["(file): no such file"])
    data = {**sumocfg_scenario(p), **(overrides or {})}
    s = parse_scenario({"duration_s": 60.0, **data}, p)
    if "duration_s" not in data and s.ego.take_over is not None:
        start = take_over_start(s)
        if start is not None:
            d = cfg_duration_s(start[0], start[1], s.road.length_m)
            notes = s.notes + (f"duration_s: {d:g} s (until the ego, at its starting speed, is 10 m before the "
                               f"road's end at {s.road.length_m:g} m; within [8, 60] s)",)
            s = parse_scenario({**s.model_dump(mode="json"), "duration_s": d}, p)
            s._notes = notes
    s._source_dir = Path(os.path.abspath(p)).parent
    return s


def demand_per_lane_vph(s: Scenario) -> list[float]:
    if s.traffic.demand_vph_per_lane is not None:
        return list(s.traffic.demand_vph_per_lane)
    return [PRESET_DEMAND_VPH[s.traffic.preset]] * s.road.lanes
