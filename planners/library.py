"""The plan library: named ego plans with magnitudes, and how they become backend commands.

A `Plan` is a recipe (kind, acceleration, lane change and its timing); `realise` turns it into
an `EgoPlan` for a given ego state: the ego's future centre at 5 Hz for 5 s in the world frame
and the 25 `EgoCommand`s that produce exactly that path in either backend (the ego kinematics
are epgsim's own, `epgsim.sim.ego`, so the path the predictor is given is the path driven).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from epgsim.core import N_FUTURE, STEP_S, EgoCommand, Scene
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, leader_gap_of, step_ego

#: kind -> (default acceleration [m/s^2], lane change: +1 left, -1 right, 0 none)
KINDS: dict[str, tuple[float, int]] = {
    "keep": (0.0, 0),
    "accelerate": (1.0, 0),
    "decelerate": (-2.0, 0),
    "change_left": (0.0, +1),
    "change_right": (0.0, -1),
    "decelerate_left": (-1.5, +1),
    "decelerate_right": (-1.5, -1),
    "accelerate_left": (1.0, +1),
    "accelerate_right": (1.0, -1),
}


@dataclass(frozen=True)
class Plan:
    """A named plan: constant ``accel_mps2`` for ``accel_duration_s`` (then hold speed), and a
    lane change (``lane_change`` +1 left / -1 right) starting at ``lane_change_at_s``.

    ``target_speed_mps``: the speed [m/s] at which the acceleration stops and the speed is held
    (`speed_target`); unset, a plan that speeds up stops at the road's speed limit
    (``EgoLimits.idm_desired_speed_mps``) and one that slows down brakes for its whole duration.
    A plan that speeds up with a target below the ego's speed (or slows down with one above
    it) holds its speed."""

    name: str
    kind: str
    accel_mps2: float
    lane_change: int = 0
    lane_change_s: float = 3.0
    lane_change_at_s: float = 0.0
    accel_duration_s: float = 5.0
    target_speed_mps: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown plan kind {self.kind!r}; known: {', '.join(KINDS)}")

    @classmethod
    def of(cls, kind: str, name: str | None = None, accel_mps2: float | None = None, **kw) -> "Plan":
        a, lc = KINDS[kind] if kind in KINDS else (0.0, 0)
        return cls(name=name or kind, kind=kind, accel_mps2=a if accel_mps2 is None else accel_mps2, lane_change=lc, **kw)

    @classmethod
    def from_spec(cls, spec) -> "Plan":
        """The plan of a scenario's `epgsim.scenario.PlanSpec` (the kind's default where its
        acceleration is unset)."""
        return cls.of(spec.kind, name=spec.name, accel_mps2=spec.accel_mps2, lane_change_s=spec.lane_change_s,
                      target_speed_mps=spec.target_speed_mps)

    def commands(self, n_steps: int = N_FUTURE) -> list[EgoCommand]:
        """The backend commands, one per 0.2 s step."""
        lc_step = round(self.lane_change_at_s / STEP_S)
        accel_steps = round(self.accel_duration_s / STEP_S)
        return [
            EgoCommand(acceleration=self.accel_mps2 if k < accel_steps else 0.0,
                       lane_change=self.lane_change if k == lc_step else 0,
                       lane_change_s=self.lane_change_s)
            for k in range(n_steps)
        ]


@dataclass(frozen=True)
class EgoPlan:
    """A plan realised from one ego state.

    Shapes: future (25, 2) [m] world-frame centre at t + 0.2 s ... t + 5 s; speed (25,) [m/s].
    ``leaves_road``: a lane change beyond the mainline was asked for (not executed);
    ``breaks_comfort``: the plan's acceleration lies outside the comfort limits (clipped).
    """

    plan: Plan
    future: np.ndarray
    speed: np.ndarray
    commands: tuple[EgoCommand, ...]
    leaves_road: bool
    breaks_comfort: bool

    @property
    def name(self) -> str:
        return self.plan.name


def speed_target(plan: Plan, limits: EgoLimits) -> float | None:
    """The speed [m/s] at which ``plan``'s acceleration stops: its ``target_speed_mps``; unset,
    the road's speed limit (``limits.idm_desired_speed_mps``) for a plan that speeds up, and
    none (brake for the whole duration) for one that slows down or holds its speed."""
    if plan.target_speed_mps is not None:
        return plan.target_speed_mps
    return limits.idm_desired_speed_mps if plan.accel_mps2 > 0 else None


def _towards(a: float, speed_mps: float, target_mps: float | None) -> float:
    """Acceleration ``a`` [m/s^2] for one step, cut so that the speed stops at ``target_mps``
    (reached exactly, then held): 0 once there or beyond it in ``a``'s direction."""
    if target_mps is None or a == 0.0:
        return a
    room = target_mps - speed_mps
    if a > 0:
        return min(a, room / STEP_S) if room > 1e-9 else 0.0
    return max(a, room / STEP_S) if room < -1e-9 else 0.0


def realise(plan: Plan, ego: EgoState, road: RoadGeometry, limits: EgoLimits,
            n_steps: int = N_FUTURE, traffic: Scene | None = None) -> EgoPlan:
    """Play ``plan`` on the ego's own kinematics: the exact path a backend drives.

    Each step holds the plan's acceleration (clipped to the comfort limits) until its speed
    reaches `speed_target` (then holds that speed). With ``traffic`` (the other vehicles now,
    world frame, the ego not among them), the acceleration is also capped, step by step, by IDM
    towards the leader it will have if every other vehicle keeps its current velocity (a plan
    that follows, rather than drives into, a slower leader). IDM's desired speed is unbounded
    while the plan speeds up (IDM's interaction term alone: the plan itself stops at its
    target), else the largest of the ego's cruise speed, 1 m/s and its speed now, so that no
    plan is pulled back to the insertion speed on a free road and ``keep`` holds its speed
    exactly. The result is still one fixed path: its commands carry the accelerations
    actually used, so the backend drives exactly the path the predictor is given."""
    recipe = plan.commands(n_steps)
    target = speed_target(plan, limits)
    cmds: list[EgoCommand] = []
    xy = np.empty((n_steps, 2))
    speed = np.empty(n_steps)
    state = ego
    if traffic is not None:
        speed_x = traffic.velocity[:, 0]
    for k, c in enumerate(recipe):
        a = _towards(state.acceleration_for(c, limits, None), state.speed_mps, target)
        if traffic is not None:  # the traffic k steps on at constant velocity
            gap, v_lead = leader_gap_of(traffic.xy + traffic.velocity * (k * STEP_S), traffic.size, speed_x,
                                        state.x_m, state.y_m, state.length_m, state.width_m)
            speeding_up = (c.acceleration or 0.0) > 0 and target is not None
            # speeding up: IDM's interaction term alone (no free-road term: `_towards` already
            # stops at the target, and the free-road term would hold every magnitude back alike
            # near the limit: 0.8 and 2.0 m/s^2 gave the same path at 26 of 30 m/s)
            v0 = math.inf if speeding_up else max(state.cruise_mps, 1.0, state.speed_mps)
            a = min(a, state.idm_cap(c, limits, gap, v_lead, desired_speed_mps=v0))
        c = replace(c, acceleration=a)
        cmds.append(c)
        state = step_ego(state, c, limits, road, None, substeps=1)[-1]
        xy[k] = (state.x_m, state.y_m)
        speed[k] = state.speed_mps
    target_lane = ego.lane - plan.lane_change
    leaves = plan.lane_change != 0 and not 0 <= target_lane < road.n_lanes
    comfort = not -limits.decel_max_mps2 <= plan.accel_mps2 <= limits.accel_max_mps2
    return EgoPlan(plan, xy, speed, tuple(cmds), leaves, comfort)


def random_plan(rng: np.random.Generator, kinds: tuple[str, ...] | None = None) -> Plan:
    """A plan with randomised kind, magnitude and timing (for plan diversity in training data)."""
    kinds = tuple(kinds or KINDS)
    kind = kinds[int(rng.integers(len(kinds)))]
    a0, lc = KINDS[kind]
    if a0 > 0:
        a = float(rng.uniform(0.4, 2.0))
    elif a0 < 0:
        a = float(rng.uniform(-3.5, -0.5))
    else:
        a = float(rng.uniform(-0.3, 0.3))
    return Plan(
        name=kind, kind=kind, accel_mps2=round(a, 3), lane_change=lc,
        lane_change_s=round(float(rng.uniform(2.0, 4.0)), 1),
        lane_change_at_s=round(float(rng.uniform(0.0, 1.6)) / STEP_S) * STEP_S,
        accel_duration_s=round(float(rng.uniform(1.5, 5.0)) / STEP_S) * STEP_S,
    )
