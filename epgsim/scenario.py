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
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, PrivateAttr, ValidationError

from epgsim.core import NEIGHBOUR_LONGITUDINAL_M
from epgsim.inputs import InputError, json_ready, load_yaml


class ScenarioError(Exception):
    """A scenario file that cannot be used; ``errors`` are ``"field.path: message"`` lines."""

    def __init__(self, path: str | Path, errors: list[str]):
        self.path = str(path)
        self.errors = errors
        super().__init__("\n".join(f"{self.path}: {e}" for e in errors))


@dataclass(frozen=True)
class Bounds:
    """The closed interval a `Range` field must lie in (metadata for `epgsim.scenario_doc`;
    the check itself is the `AfterValidator` beside it)."""

    lo: float
    hi: float


def _in_range(lo: float, hi: float):
    def check(v: float) -> float:
        if not lo <= v <= hi:
            raise ValueError(f"must be in [{lo:g}, {hi:g}]")
        return v

    return AfterValidator(check)


def Range(lo: float, hi: float, kind=float):  # noqa: N802 - reads like a type
    return Annotated[kind, _in_range(lo, hi), Bounds(lo, hi)]


def _pair(v):
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ValueError(f"must be two numbers [lo, hi], got {v!r}")
    return tuple(v)


def _ordered(lo_hi: tuple[float, float]) -> tuple[float, float]:
    if lo_hi[0] > lo_hi[1]:
        raise ValueError(f"the lower bound {lo_hi[0]:g} is above the upper {lo_hi[1]:g}")
    return lo_hi


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Ramp(_Model):
    """On-ramp merge: a one-lane ramp joins an acceleration lane right of the mainline."""

    merge_x_m: Range(50.0, 20000.0) = Field(
        400.0, description="Where the acceleration lane begins, along the road (x) in metres from its start; "
        "the acceleration lane must end at least 50 m before `road.length_m`.")
    accel_lane_length_m: Range(30.0, 2000.0) = Field(
        150.0, description="Length of the acceleration lane right of the rightmost mainline lane, in metres: "
        "ramp vehicles merge into the mainline along it.")
    ramp_length_m: Range(50.0, 2000.0) = Field(
        200.0, description="Length of the ramp before the acceleration lane begins, in metres.")
    demand_vph: Range(0.0, 2500.0) = Field(
        600.0, description="Flow entering from the ramp, in vehicles per hour.")


class Bottleneck(_Model):
    """A reduced-speed zone downstream (a real bottleneck, so that stop-and-go waves form)."""

    start_x_m: Range(0.0, 20000.0) = Field(
        description="Where the slow zone begins, along the road (x) in metres from its start; must lie on the road.")
    length_m: Range(10.0, 5000.0) = Field(200.0, description="Length of the slow zone, in metres.")
    speed_limit_mps: Range(1.0, 45.0) = Field(
        12.0, description="Speed limit within the zone, in metres per second: demand above the zone's "
        "capacity builds the queue the ego drives in.")


class Road(_Model):
    """The road: a straight multi-lane freeway, optionally with an on-ramp and a bottleneck."""

    type: Literal["straight", "onramp"] = Field(
        "straight", description="`straight`: the mainline only; `onramp`: a one-lane on-ramp joins it "
        "from the right (`road.ramp` is then required).")
    lanes: Range(1, 8, int) = Field(5, description="Number of mainline lanes, numbered from the left (0 = leftmost).")
    length_m: Range(200.0, 20000.0) = Field(2000.0, description="Length of the mainline, in metres.")
    lane_width_m: Range(2.5, 5.0) = Field(3.7, description="Width of every lane, in metres (3.7 m = 12 ft, as on "
                                          "the NGSIM freeways).")
    speed_limit_mps: Range(5.0, 45.0) = Field(29.06, description="Mainline speed limit, in metres per second "
                                              "(29.06 m/s = 65 mph).")
    ramp: Ramp | None = Field(None, description="The on-ramp: required when `road.type` is `onramp`, "
                              "not allowed when it is `straight`.")
    bottleneck: Bottleneck | None = Field(None, description="A reduced-speed zone downstream; unset: none "
                                          "(congestion needs one: see `traffic.preset`).")


class Mix(_Model):
    """Shares of the vehicle classes (they must sum to 1)."""

    car: Range(0.0, 1.0) = Field(0.9, description="Share of cars, a fraction; car + truck + motorcycle must sum to 1.")
    truck: Range(0.0, 1.0) = Field(0.07, description="Share of trucks, a fraction.")
    motorcycle: Range(0.0, 1.0) = Field(0.03, description="Share of motorcycles, a fraction.")


class Behaviour(_Model):
    """Driver model parameters (SUMO Krauss + LC2013; highway-env IDM + MOBIL), NGSIM-like
    defaults: 1.2-1.5 s time headways, 2.5 m standstill gaps, speed spread 10%."""

    time_headway_s: Range(0.3, 4.0) = Field(
        1.2, description="The drivers' desired time headway to their leader, in seconds (SUMO tau, IDM T).")
    min_gap_m: Range(0.5, 10.0) = Field(
        2.5, description="The drivers' standstill gap to their leader, in metres (SUMO minGap, IDM s0).")
    accel_mps2: Range(0.3, 5.0) = Field(
        2.0, description="The drivers' maximum acceleration, in metres per second squared.")
    decel_mps2: Range(0.5, 9.0) = Field(
        3.5, description="The drivers' comfortable deceleration, in metres per second squared (a magnitude).")
    imperfection: Range(0.0, 1.0) = Field(
        0.5, description="Driver imperfection: SUMO's Krauss sigma (0 drives perfectly); on highway-env the "
        "scale of a small random acceleration noise.")
    speed_factor_mean: Range(0.5, 1.5) = Field(
        1.0, description="Mean of the drivers' desired speed divided by the speed limit (a ratio).")
    speed_factor_dev: Range(0.0, 0.5) = Field(
        0.1, description="Standard deviation of that ratio across drivers.")
    lc_strategic: Range(0.0, 10.0) = Field(
        1.0, description="SUMO LC2013 lcStrategic: eagerness for lane changes that follow the route "
        "(higher: earlier).")
    lc_cooperative: Range(0.0, 1.0) = Field(
        1.0, description="SUMO LC2013 lcCooperative: willingness to change lanes to let others in (0: none).")
    lc_speed_gain: Range(0.0, 10.0) = Field(
        1.0, description="SUMO LC2013 lcSpeedGain: eagerness to change lanes to drive faster.")
    lc_keep_right: Range(0.0, 10.0) = Field(
        1.0, description="SUMO LC2013 lcKeepRight: eagerness to return to the right.")
    lane_change_duration_s: Range(0.5, 10.0) = Field(
        3.0, description="Duration of the traffic's lane changes, in seconds: smooth lateral motion, "
        "never one-step jumps.")


#: Demand per lane [veh/h] of the congestion presets. Congestion needs a bottleneck too
#: (`Road.bottleneck`): demand above its capacity builds the queue the ego drives in. Measured in
#: SUMO with a 8 m/s bottleneck: "moderate" gives about 50 vehicles within +/-150 m of the ego on
#: 5 lanes at 12 m/s (NGSIM US-101 excerpts: about 45 veh/km/lane at a median 13.7 m/s).
PRESET_DEMAND_VPH = {"free": 1000.0, "moderate": 2100.0, "congested": 2400.0}


class Traffic(_Model):
    """The other vehicles: demand, classes, driver behaviour and warm-up."""

    preset: Literal["free", "moderate", "congested"] = Field(
        "moderate", description="The demand per mainline lane when `demand_vph_per_lane` is unset: "
        + ", ".join(f"`{k}` {v:g}" for k, v in PRESET_DEMAND_VPH.items())
        + " vehicles per hour per lane (congestion also needs a `road.bottleneck`).")
    demand_vph_per_lane: list[Range(0.0, 3000.0)] | None = Field(
        None, description="Explicit demand of each mainline lane, from the left, in vehicles per hour per "
        "lane: one value per lane (`road.lanes`); overrides the preset's demand.")
    mix: Mix = Field(Mix(), description="The shares of the vehicle classes.")
    behaviour: Behaviour = Field(Behaviour(), description="The driver model's parameters.")
    warmup_s: Range(0.0, 1200.0) = Field(
        90.0, description="Traffic simulated before the ego is inserted, in seconds (highway-env caps it, "
        "`epgsim.sim.highway.MAX_WARMUP_S`: its traffic lives in a window around the ego).")


class Comfort(_Model):
    """The ego's acceleration limits: a plan asking for more is clipped (and flagged)."""

    accel_max_mps2: Range(0.1, 5.0) = Field(
        2.0, description="The ego's maximum acceleration, in metres per second squared.")
    decel_max_mps2: Range(0.1, 9.0) = Field(
        4.0, description="The ego's maximum deceleration, in metres per second squared (a magnitude).")


class Ego(_Model):
    """The controlled vehicle: where it starts, its size and its comfort limits."""

    lane: Range(0, 7, int) = Field(
        2, description="The ego's starting lane, from the left (0 = leftmost); must be below `road.lanes`.")
    start_x_m: Range(0.0, 20000.0) | None = Field(
        None, description="The ego's starting position along the road, in metres; unset: 40% of "
        "`road.length_m`. Must be at least 100 m before the end of the road.")
    speed_mps: Range(0.0, 45.0) | None = Field(
        None, description="The ego's starting speed, in metres per second; unset: the speed of the traffic "
        "around it.")
    length_m: Range(2.0, 20.0) = Field(4.8, description="The ego's length, in metres.")
    width_m: Range(1.0, 3.0) = Field(1.9, description="The ego's width, in metres.")
    comfort: Comfort = Field(Comfort(), description="The ego's acceleration limits.")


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

    checkpoint: str = Field("default", description="The predictor's checkpoint: `default` (the shipped one) "
                            "or a path to a checkpoint file (relative to the working directory); "
                            "`epgsim validate` loads it.")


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

    def content_hash(self) -> str:
        """sha256 of the validated content (defaults filled in), independent of formatting."""
        content = self.model_dump(mode="json")
        if self.scoring == Scoring():  # added after datasets existed: at its default it is left
            del content["scoring"]  # out, so they keep their hashes (scoring changes no data)
        if self.generation.imperfection_range == Generation().imperfection_range:
            del content["generation"]["imperfection_range"]  # the same: added after datasets existed
        text = json.dumps(content, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def _format_loc(loc: tuple) -> str:
    parts = []
    for p in loc:
        if isinstance(p, int):
            parts.append(f"[{p}]")
        elif p.startswith(("function-after", "literal[", "function-")):
            continue
        else:
            parts.append(("." if parts else "") + p)
    return "".join(parts) or "(top level)"


def format_validation_error(err: dict) -> str:
    """One pydantic error as ``field.path: message`` (the project's wording)."""
    loc = _format_loc(err["loc"])
    if not loc.isprintable():  # a key with a line break or a control character: one line all the same
        loc = repr(loc)
    kind = err["type"]
    if kind == "string_pattern_mismatch" and loc == "name":
        return f"{loc}: must be a plain file name (letters, digits, '_', '-', '.'; starting with a letter or digit)"
    if kind == "extra_forbidden":
        return f"{loc}: unknown key"
    if kind == "missing":
        return f"{loc}: required"
    if kind == "literal_error":
        return f"{loc}: must be one of {err['ctx']['expected']}"
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    return f"{loc}: {msg[0].lower() + msg[1:]}"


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


def _cross_checks(s: Scenario) -> list[str]:
    errs = []
    mix = s.traffic.mix
    total = mix.car + mix.truck + mix.motorcycle
    if abs(total - 1.0) > 1e-6:
        errs.append(f"traffic.mix: shares must sum to 1 (got {total:g})")
    if s.ego.lane >= s.road.lanes:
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
    if s.ego_start_x_m >= s.road.length_m - 100:
        errs.append("ego.start_x_m: must be at least 100 m before the end of the road")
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


def parse_scenario(data: object, path: str | Path = "<scenario>") -> Scenario:
    """Validate a mapping; raises `ScenarioError` with every problem found."""
    if not isinstance(data, dict):
        raise ScenarioError(path, ["(top level): must be a mapping of keys to values"])
    try:
        # strict types as JSON has them: no bool or string for a number, no number for a string;
        # a YAML value JSON has no type for (a date) goes in as its text, for the field to reject
        s = Scenario.model_validate_json(json.dumps(json_ready(data)), strict=True)
    except ValidationError as e:
        raise ScenarioError(path, [format_validation_error(err) for err in e.errors()]) from None
    errs = _cross_checks(s)
    if errs:
        raise ScenarioError(path, errs)
    return s


def load_scenario(path: str | Path, overrides: dict | None = None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` are merged into the top level. The result
    remembers the file's directory (`Scenario.source_dir`: where `planner` modules are found)."""
    p = Path(path)
    try:
        data = load_yaml(p)
    except InputError as e:
        raise ScenarioError(p, [f"(file): {e.message}"]) from None
    if overrides and isinstance(data, dict):
        data = {**data, **overrides}
    s = parse_scenario(data, p)
    s._source_dir = Path(os.path.abspath(p)).parent  # absolute, symlinks kept: where the user put the file
    return s


def demand_per_lane_vph(s: Scenario) -> list[float]:
    if s.traffic.demand_vph_per_lane is not None:
        return list(s.traffic.demand_vph_per_lane)
    return [PRESET_DEMAND_VPH[s.traffic.preset]] * s.road.lanes
