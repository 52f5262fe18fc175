"""Scenario files: the YAML schema (pydantic), loading, and error messages with field paths.

Every length is in metres, speed in m/s, time in seconds, flow in vehicles per hour; the unit
is in the field name (``_m``, ``_mps``, ``_s``, ``_vph``). Unknown keys are rejected.
Lanes are numbered from the LEFT, 0 = leftmost (see `epgsim.sim.base`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError


class ScenarioError(Exception):
    """A scenario file that cannot be used; ``errors`` are ``"field.path: message"`` lines."""

    def __init__(self, path: str | Path, errors: list[str]):
        self.path = str(path)
        self.errors = errors
        super().__init__("\n".join(f"{self.path}: {e}" for e in errors))


def _in_range(lo: float, hi: float):
    def check(v: float) -> float:
        if not lo <= v <= hi:
            raise ValueError(f"must be in [{lo:g}, {hi:g}]")
        return v

    return AfterValidator(check)


def Range(lo: float, hi: float, kind=float):  # noqa: N802 - reads like a type
    return Annotated[kind, _in_range(lo, hi)]


def _pair(v):
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ValueError(f"must be two numbers [lo, hi], got {v!r}")
    return v


def _ordered(lo_hi: tuple[float, float]) -> tuple[float, float]:
    if lo_hi[0] > lo_hi[1]:
        raise ValueError(f"the lower bound {lo_hi[0]:g} is above the upper {lo_hi[1]:g}")
    return lo_hi


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Ramp(_Model):
    """On-ramp merge: a one-lane ramp joins an acceleration lane right of the mainline."""

    merge_x_m: Range(50.0, 20000.0) = 400.0  # where the acceleration lane begins along x
    accel_lane_length_m: Range(30.0, 2000.0) = 150.0
    ramp_length_m: Range(50.0, 2000.0) = 200.0
    demand_vph: Range(0.0, 2500.0) = 600.0


class Bottleneck(_Model):
    """A reduced-speed zone downstream (a real bottleneck, so that stop-and-go waves form)."""

    start_x_m: Range(0.0, 20000.0)
    length_m: Range(10.0, 5000.0) = 200.0
    speed_limit_mps: Range(1.0, 45.0) = 12.0


class Road(_Model):
    type: Literal["straight", "onramp"] = "straight"
    lanes: Range(1, 8, int) = 5
    length_m: Range(200.0, 20000.0) = 2000.0
    lane_width_m: Range(2.5, 5.0) = 3.7  # NGSIM freeways: 12 ft
    speed_limit_mps: Range(5.0, 45.0) = 29.06  # 65 mph
    ramp: Ramp | None = None
    bottleneck: Bottleneck | None = None


class Mix(_Model):
    """Shares of the vehicle classes (they must sum to 1)."""

    car: Range(0.0, 1.0) = 0.9
    truck: Range(0.0, 1.0) = 0.07
    motorcycle: Range(0.0, 1.0) = 0.03


class Behaviour(_Model):
    """Driver model parameters (SUMO Krauss + LC2013; highway-env IDM + MOBIL), NGSIM-like
    defaults: 1.2-1.5 s time headways, 2.5 m standstill gaps, speed spread 10%."""

    time_headway_s: Range(0.3, 4.0) = 1.2
    min_gap_m: Range(0.5, 10.0) = 2.5
    accel_mps2: Range(0.3, 5.0) = 2.0
    decel_mps2: Range(0.5, 9.0) = 3.5
    imperfection: Range(0.0, 1.0) = 0.5  # SUMO sigma; highway-env: speed noise scale
    speed_factor_mean: Range(0.5, 1.5) = 1.0  # desired speed / speed limit
    speed_factor_dev: Range(0.0, 0.5) = 0.1
    lc_strategic: Range(0.0, 10.0) = 1.0
    lc_cooperative: Range(0.0, 1.0) = 1.0
    lc_speed_gain: Range(0.0, 10.0) = 1.0
    lc_keep_right: Range(0.0, 10.0) = 1.0
    lane_change_duration_s: Range(0.5, 10.0) = 3.0  # smooth lateral motion, never one-step jumps


class Traffic(_Model):
    preset: Literal["free", "moderate", "congested"] = "moderate"
    demand_vph_per_lane: list[Range(0.0, 3000.0)] | None = None  # overrides the preset's demand
    mix: Mix = Mix()
    behaviour: Behaviour = Behaviour()
    warmup_s: Range(0.0, 1200.0) = 90.0


class Comfort(_Model):
    accel_max_mps2: Range(0.1, 5.0) = 2.0
    decel_max_mps2: Range(0.1, 9.0) = 4.0


class Ego(_Model):
    lane: Range(0, 7, int) = 2
    start_x_m: Range(0.0, 20000.0) | None = None  # default: 40% of the road
    speed_mps: Range(0.0, 45.0) | None = None  # default: the speed of the traffic around it
    length_m: Range(2.0, 20.0) = 4.8
    width_m: Range(1.0, 3.0) = 1.9
    comfort: Comfort = Comfort()


class Sampling(_Model):
    rate_hz: Literal[5] = 5
    history_s: Literal[3.0] = 3.0
    horizon_s: Literal[5.0] = 5.0


class Neighbourhood(_Model):
    longitudinal_m: Range(1.0, 300.0) = 27.43  # +/-90 ft
    adjacent_lanes: Range(0, 3, int) = 1


PLAN_KINDS = ("keep", "accelerate", "decelerate", "change_left", "change_right", "decelerate_left",
              "decelerate_right", "accelerate_left", "accelerate_right")


class PlanSpec(_Model):
    name: str = Field(min_length=1)
    kind: Literal[PLAN_KINDS]  # type: ignore[valid-type]
    accel_mps2: Range(-6.0, 4.0) | None = None  # magnitude; the kind's default when omitted
    lane_change_s: Range(1.0, 8.0) = 3.0


def _default_plans() -> list[PlanSpec]:
    return [PlanSpec(name=k, kind=k) for k in ("keep", "accelerate", "decelerate", "change_left",
                                                 "change_right", "decelerate_left")]


class Generation(_Model):
    """Training-data generation (`epgsim generate`)."""

    planned_share: Range(0.0, 1.0) = 0.5  # share of the ego's decision segments that follow a drawn plan
    decision_period_s: Range(1.0, 20.0) = 5.0  # a new plan (or natural driving) every ... [s]
    branches_per_decision: Range(0, 5, int) = 1  # counterfactual branches played at each decision
    # what the branches play: "drawn" plans (random kind, magnitude and timing, capped by IDM,
    # lane changes only into gaps), or "library": every plan of `plans`, realised exactly as the
    # closed loop realises its candidates (executed lane changes; branches_per_decision ignored)
    branch_plans: Literal["drawn", "library"] = "drawn"
    other_egos_radius_m: Range(0.0, 500.0) = 60.0  # other vehicles this close to the ego also serve as egos
    other_egos_stride_s: Range(0.2, 10.0) = 1.0  # ... every ... seconds (natural windows)
    vary_traffic: bool = True  # draw demand, bottleneck speed and driver imperfection per episode
    # ... the driver imperfection (SUMO sigma) from U(lo, hi). The default (0.3, 0.8) predates
    # the default scenario's tuning to US-101 (imperfection 1.0), which it never reaches
    imperfection_range: Annotated[tuple[Range(0.0, 1.0), Range(0.0, 1.0)], BeforeValidator(_pair),
                                  AfterValidator(_ordered)] = (0.3, 0.8)


class Scoring(_Model):
    """The plan score of the closed loop (`epgsim.evaluate.scoring`)."""

    #: None: C_ttc is 1 whenever the 0.95 s TTC bound holds; else a soft margin [s]: C_ttc rises
    #: from 0 at the bound to 1 at this TTC, so plans that come close lose score (the violation
    #: itself, and what is reported, stays nuPlan's 0.95 s)
    ttc_soft_s: Range(1.0, 10.0) | None = None
    #: the braking-leader check (`epgsim.evaluate.braking`): on the predicted futures that the
    #: selectors score, the agents ahead that are braking are held to no more than their
    #: constant-deceleration extrapolation. On by default since session 8 (adopted by a rule
    #: fixed in advance, on held-out seeds: results/benchmarks/braking_check/)
    braking_check: bool = True
    #: the far-lane entrant check (`epgsim.evaluate.entrants`): each lane change is also scored
    #: against hypothetical copies of the vehicles beyond its target lane changing into it now
    entrant_check: bool = False


class Predictor(_Model):
    checkpoint: str = "default"  # "default" or a path


class Output(_Model):
    dir: str = "results/runs"


class Scenario(_Model):
    name: str = Field(min_length=1)
    seed: Range(0, 2**31 - 1, int) = 0
    duration_s: Range(1.0, 3600.0) = 60.0
    backend: Literal["sumo", "highway_env"]
    road: Road = Road()
    traffic: Traffic = Traffic()
    ego: Ego = Ego()
    sampling: Sampling = Sampling()
    neighbourhood: Neighbourhood = Neighbourhood()
    plans: list[PlanSpec] = Field(default_factory=_default_plans)
    planner: str | None = None  # "module:Class"; default: the plan library of `planners`
    generation: Generation = Generation()
    predictor: Predictor = Predictor()
    scoring: Scoring = Scoring()
    output: Output = Output()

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


#: Demand per lane [veh/h] of the congestion presets. Congestion needs a bottleneck too
#: (`Road.bottleneck`): demand above its capacity builds the queue the ego drives in. Measured in
#: SUMO with a 8 m/s bottleneck: "moderate" gives about 50 vehicles within +/-150 m of the ego on
#: 5 lanes at 12 m/s (NGSIM US-101 excerpts: about 45 veh/km/lane at a median 13.7 m/s).
PRESET_DEMAND_VPH = {"free": 1000.0, "moderate": 2100.0, "congested": 2400.0}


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


def _format_error(err: dict) -> str:
    loc = _format_loc(err["loc"])
    kind = err["type"]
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
    if s.road.bottleneck is not None and s.road.bottleneck.start_x_m >= s.road.length_m:
        errs.append("road.bottleneck.start_x_m: must lie on the road")
    names = [p.name for p in s.plans]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        errs.append(f"plans: duplicate plan names {dup}")
    if not s.plans:
        errs.append("plans: at least one plan is needed")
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
        s = Scenario.model_validate(data)
    except ValidationError as e:
        raise ScenarioError(path, [_format_error(err) for err in e.errors()]) from None
    errs = _cross_checks(s)
    if errs:
        raise ScenarioError(path, errs)
    return s


def load_scenario(path: str | Path, overrides: dict | None = None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` are merged into the top level."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ScenarioError(p, [f"(file): cannot read: {e.strerror}"]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(p, [f"(file): YAML syntax error{where}: {getattr(e, 'problem', e)}"]) from None
    if overrides and isinstance(data, dict):
        data = {**data, **overrides}
    return parse_scenario(data, p)


def demand_per_lane_vph(s: Scenario) -> list[float]:
    if s.traffic.demand_vph_per_lane is not None:
        return list(s.traffic.demand_vph_per_lane)
    return [PRESET_DEMAND_VPH[s.traffic.preset]] * s.road.lanes
