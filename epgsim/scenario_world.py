"""Scenario schema, the simulated world: the road, the traffic and the ego (the rest of the
schema, loading and the cross-field checks: `epgsim.scenario`, which re-exports these names).

Units in field names (``_m``, ``_mps``, ``_mps2``, ``_s``, ``_vph``); unknown keys are rejected;
lanes are numbered from the LEFT, 0 = leftmost. Every field carries a ``description``
(`epgsim.scenario_doc` renders them into docs/scenarios.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field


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
    """The road: a generated straight multi-lane freeway, optionally with an on-ramp and a
    bottleneck, or a user's own SUMO network (`sumo_net`, docs/sumo_files.md)."""

    type: Literal["straight", "onramp", "sumo_net"] = Field(
        "straight", description="`straight`: the mainline only; `onramp`: a one-lane on-ramp joins it "
        "from the right (`road.ramp` is then required); `sumo_net`: a SUMO network file (`road.net_file` or "
        "`road.sumocfg`; backend `sumo`), whose `lanes`, `length_m`, `lane_width_m` and `speed_limit_mps` "
        "are taken from the network along `road.route`.")
    lanes: Range(1, 8, int) = Field(5, description="Number of mainline lanes, numbered from the left (0 = leftmost); "
                                    "`sumo_net`: the lanes of the route's first edge.")
    length_m: Range(10.0, 20000.0) = Field(2000.0, description="Length of the mainline, in metres (at least 200 m "
                                           "on a generated road); `sumo_net`: the route's length.")
    lane_width_m: Range(2.5, 5.0) = Field(3.7, description="Width of every lane, in metres (3.7 m = 12 ft, as on "
                                          "the NGSIM freeways); `sumo_net`: the mean of the first edge's lanes.")
    speed_limit_mps: Range(5.0, 45.0) = Field(29.06, description="Mainline speed limit, in metres per second "
                                              "(29.06 m/s = 65 mph); `sumo_net`: the fastest lane of the route.")
    net_file: str | None = Field(None, description="`sumo_net`: the SUMO network (`.net.xml`), relative to the "
                                 "scenario file's folder (recorded as an absolute path).")
    route_files: list[str] | None = Field(None, description="`sumo_net`: SUMO route files (`.rou.xml`) whose "
                                          "vehicles join the traffic (`traffic.source`), relative to the scenario "
                                          "file's folder; their routes are repaired where SUMO would refuse them.")
    additional_files: list[str] | None = Field(None, description="`sumo_net`: SUMO additional files whose "
                                               "`vType`s the route files use (nothing else of them is read).")
    sumocfg: str | None = Field(None, description="`sumo_net`: a SUMO configuration (`.sumocfg`) that names the "
                                "network, route and additional files (then leave those three unset); its "
                                "`lanechange.duration` and `time-to-teleport` are honoured.")
    route: list[str] | None = Field(None, description="`sumo_net`: the edge ids of the road's reference route, "
                                    "the x axis of the world frame (docs/sumo_files.md); unset: the path from an "
                                    "entry edge to an exit edge with the most lane-metres.")
    entry_demand_vph: Range(0.0, 3000.0) = Field(
        600.0, description="`sumo_net` with epgsim's traffic: the flow entering from each entry edge of the "
        "network other than the route's first (an on-ramp), in vehicles per hour.")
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
    lane_change_duration_s: Range(0.5, 20.0) = Field(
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
    source: Literal["epgsim", "files", "both"] | None = Field(
        None, description="`sumo_net`: whose vehicles drive: epgsim's demand (`epgsim`), the route files' "
        "(`files`), or both; unset: `files` when there are route files, else `epgsim`.")
    teleport_after_s: Range(-1.0, 3600.0) = Field(
        300.0, description="SUMO's time-to-teleport: a vehicle stuck this long, in seconds, jumps ahead; -1: "
        "never (`sumo_net` with `road.sumocfg`: the configuration's value).")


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
    take_over: str | None = Field(
        None, description="`sumo_net` with route files: the id of a route files' vehicle that becomes the ego "
        "when it departs (its place, speed and size; `lane`, `start_x_m`, `speed_mps` then unset), or `auto`: "
        "of the vehicles that depart first, the one whose start is nearest the middle of the road (recorded as "
        "its id). Unset: the ego is placed by `lane` and `start_x_m`.")
