"""The ego's own kinematics, shared by every backend.

The ego is driven by epgsim, never by a simulator's driver model: each backend places the ego
where `EgoState.advance` puts it (SUMO with ``moveToXY``, highway-env by setting the pose), so
the path that a plan describes is the path the simulator drives, in both backends alike.

Longitudinal: one acceleration per `STEP_S` (5 Hz control), from the command, clipped to the
comfort limits, optionally capped by IDM towards the leader. Lateral: a lane change moves the
centre from its current y to the target lane centre along a quintic (minimum-jerk) profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from epgsim.core import STEP_S, EgoCommand, Scene, min_jerk


@dataclass(frozen=True)
class EgoLimits:
    """Comfort limits and the IDM used by ``follow_leader`` (all SI)."""

    accel_max_mps2: float = 2.0
    decel_max_mps2: float = 4.0
    emergency_decel_mps2: float = 8.0  # only the IDM cap may brake harder than comfort
    idm_time_headway_s: float = 1.2
    idm_min_gap_m: float = 2.0
    idm_desired_speed_mps: float = 30.0
    speed_gain_s: float = 1.0  # time constant of target-speed tracking [s]


@dataclass(frozen=True)
class RoadGeometry:
    """What the ego needs to know of the road: lane count and width (world frame)."""

    n_lanes: int
    lane_width_m: float

    def lane_center_y(self, lane: int) -> float:
        """Centre y [m] of lane ``lane`` (0 = leftmost; ``n_lanes`` = ramp/acceleration lane)."""
        return (self.n_lanes - lane - 0.5) * self.lane_width_m

    def lane_of_y(self, y: np.ndarray | float) -> np.ndarray:
        """Lane index from lateral position; ``n_lanes`` for the area right of the mainline."""
        lane = np.floor(self.n_lanes - np.asarray(y, dtype=float) / self.lane_width_m)
        return np.clip(lane, 0, self.n_lanes).astype(np.int16)


def _quintic(tau: float) -> tuple[float, float]:
    """Minimum-jerk profile s(tau) and ds/dtau on tau in [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    s = float(min_jerk(tau))
    ds = 30.0 * tau * tau * (1.0 - tau) ** 2
    return s, ds


@dataclass(frozen=True)
class EgoState:
    """The ego's kinematic state (centre of the footprint, world frame)."""

    x_m: float
    y_m: float
    speed_mps: float  # along x
    lane: int  # target lane (the lane it is in, or changing to)
    length_m: float = 4.8
    width_m: float = 1.9
    accel_mps2: float = 0.0
    lateral_speed_mps: float = 0.0
    lc_from_y_m: float = 0.0
    lc_to_y_m: float = 0.0
    lc_elapsed_s: float = 0.0
    lc_duration_s: float = 0.0  # 0: no lane change in progress
    cruise_mps: float | None = None  # speed tracked when a command names none (default: the initial speed)

    def __post_init__(self) -> None:
        if self.cruise_mps is None:
            object.__setattr__(self, "cruise_mps", self.speed_mps)

    def _evolved(self, **changes) -> "EgoState":
        """`dataclasses.replace` without its field-by-field ``__init__`` (the hot path of every
        step and of every plan's realisation; same result: ``cruise_mps`` is always set). The
        keys must be field names: nothing checks them here."""
        new = object.__new__(EgoState)
        d = new.__dict__
        d.update(self.__dict__)
        d.update(changes)
        return new

    @property
    def heading_rad(self) -> float:
        return math.atan2(self.lateral_speed_mps, max(self.speed_mps, 1e-3))

    @property
    def changing_lane(self) -> bool:
        return self.lc_duration_s > 0.0

    def acceleration_for(self, command: EgoCommand, limits: EgoLimits, scene: Scene | None) -> float:
        """The acceleration [m/s^2] held during the next step."""
        if command.acceleration is not None:
            a = command.acceleration
        else:
            target = command.target_speed if command.target_speed is not None else self.cruise_mps
            a = (target - self.speed_mps) / limits.speed_gain_s
        a = min(max(a, -limits.decel_max_mps2), limits.accel_max_mps2)
        if command.follow_leader and scene is not None:
            gap, v_lead = leader_gap(scene, self.x_m, self.y_m, self.length_m, self.width_m, scene.ego_id)
            a = min(a, self.idm_cap(command, limits, gap, v_lead))
        return a

    def idm_cap(self, command: EgoCommand, limits: EgoLimits, gap: float | None, v_lead: float,
                desired_speed_mps: float | None = None) -> float:
        """IDM's acceleration [m/s^2] towards a leader ``gap`` m ahead (bumper to bumper) at
        ``v_lead`` m/s (None: nobody ahead, the free-road term only). IDM's desired speed is
        ``desired_speed_mps`` where given (`planners.library.realise`; infinity: the interaction
        term alone), else the command's target speed, else the cruise speed (at least 1 m/s): with the
        cruise speed, a command that asks for more speed is held back to it on a free road."""
        if desired_speed_mps is not None:
            v0 = desired_speed_mps
        else:
            v0 = command.target_speed if command.target_speed is not None else max(self.cruise_mps, 1.0)
        free = limits.accel_max_mps2 * (1.0 - (self.speed_mps / max(v0, 0.1)) ** 4)
        if gap is None:
            return max(free, -limits.decel_max_mps2)
        v = self.speed_mps
        b = limits.decel_max_mps2 / 2.0
        s_star = limits.idm_min_gap_m + v * limits.idm_time_headway_s + v * (v - v_lead) / (
            2.0 * math.sqrt(limits.accel_max_mps2 * b)
        )
        a = limits.accel_max_mps2 * (1.0 - (v / max(v0, 0.1)) ** 4 - (max(s_star, 0.0) / max(gap, 0.1)) ** 2)
        return max(a, -limits.emergency_decel_mps2)

    def start_lane_change(self, command: EgoCommand, road: RoadGeometry) -> "EgoState":
        if command.lane_change == 0 or self.changing_lane:
            return self
        target = self.lane - command.lane_change  # +1 = left = lower index
        if not 0 <= target < road.n_lanes:
            return self  # off the mainline: ignored here, flagged by the planner
        return self._evolved(
            lane=target,
            lc_from_y_m=self.y_m,
            lc_to_y_m=road.lane_center_y(target),
            lc_elapsed_s=0.0,
            lc_duration_s=command.lane_change_s,
        )

    def advance(self, accel: float, dt: float) -> "EgoState":
        """Integrate ``dt`` seconds with constant ``accel`` (speed never below 0)."""
        v0 = self.speed_mps
        if accel < 0 and v0 + accel * dt < 0:
            t_stop = v0 / -accel
            dx, v1 = v0 * t_stop / 2.0, 0.0
        else:
            v1 = v0 + accel * dt
            dx = (v0 + v1) * dt / 2.0
        y, vy = self.y_m, 0.0
        lc = dict(lc_elapsed_s=self.lc_elapsed_s, lc_duration_s=self.lc_duration_s)
        if self.changing_lane:
            elapsed = self.lc_elapsed_s + dt
            s, ds = _quintic(elapsed / self.lc_duration_s)
            y = self.lc_from_y_m + (self.lc_to_y_m - self.lc_from_y_m) * s
            vy = (self.lc_to_y_m - self.lc_from_y_m) * ds / self.lc_duration_s
            if elapsed >= self.lc_duration_s - 1e-9:
                y, vy = self.lc_to_y_m, 0.0
                lc = dict(lc_elapsed_s=0.0, lc_duration_s=0.0)
            else:
                lc = dict(lc_elapsed_s=elapsed, lc_duration_s=self.lc_duration_s)
        return self._evolved(x_m=self.x_m + dx, y_m=y, speed_mps=v1, accel_mps2=accel, lateral_speed_mps=vy, **lc)


def leader_gap(
    scene: Scene, x: float, y: float, length: float, width: float, self_id: int
) -> tuple[float | None, float]:
    """Bumper-to-bumper gap [m] and speed [m/s] of the nearest vehicle ahead that overlaps the
    lateral band of a vehicle at (x, y); (None, 0) when nobody is ahead."""
    return leader_gap_of(scene.xy, scene.size, scene.velocity[:, 0], x, y, length, width, scene.ids != self_id)


def leader_gap_of(xy: np.ndarray, size: np.ndarray, speed_x: np.ndarray, x: float, y: float, length: float,
                  width: float, others: np.ndarray | None = None) -> tuple[float | None, float]:
    """`leader_gap` on arrays: centres (n, 2) [m], sizes (n, 2) [m], longitudinal speeds (n,)
    [m/s]; ``others`` (n,) bool: which of them count (None: all)."""
    dx = xy[:, 0] - x
    ahead = (np.abs(xy[:, 1] - y) < (size[:, 1] + width) / 2.0 + 0.3) & (dx > 0)
    if others is not None:
        ahead &= others
    if not ahead.any():
        return None, 0.0
    idx = np.flatnonzero(ahead)
    gaps = dx[idx] - (size[idx, 0] + length) / 2.0
    j = int(np.argmin(gaps))
    return float(gaps[j]), float(speed_x[idx[j]])


def step_ego(
    state: EgoState, command: EgoCommand, limits: EgoLimits, road: RoadGeometry, scene: Scene | None,
    substeps: int,
) -> list[EgoState]:
    """The ego's states at the end of each of ``substeps`` equal parts of one `STEP_S`."""
    accel = state.acceleration_for(command, limits, scene)
    state = state.start_lane_change(command, road)
    dt = STEP_S / substeps
    out = []
    for _ in range(substeps):
        state = state.advance(accel, dt)
        out.append(state)
    return out
