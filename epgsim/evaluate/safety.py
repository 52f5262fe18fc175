"""Safety of a candidate ego plan against the futures of the other agents (its comfort: `epgsim.evaluate.comfort`).

Pure numpy functions, used alike on PREDICTED futures (a predictor's output) and on TRUE ones
(what the simulator then did). World frame of `epgsim.sim.base`: x along the road, y to the
LEFT, metres and seconds, CENTRE positions, heading [rad] counter-clockwise from +x.

Timeline. Every function below except `plan_safety` / `plan_safety_batch` works on one common
timeline of T steps, dt apart (dt = 0.2 s):

    ego_xy (T, 2) [m]; ego_size (2,) [m] length, width; ego_heading (T,) [rad] or None
    others_xy (N, T, 2) [m]; others_size (N, 2) [m]; others_valid (N, T) bool;
    others_heading (N, T) [rad] or None; ego_vel (T, 2), others_vel (N, T, 2) [m/s] or None

Points where ``others_valid`` is False are ignored (their coordinates may be anything, NaN
included). A heading left None is derived from the motion (`heading_from_motion`); a velocity
left None from finite differences of the positions (`velocity`).

`plan_safety` builds that timeline from a plan (`plan_safety_batch`: from K plans at once; the
private helpers below `_prep` take leading plan dimensions, the agents' sizes shared): the F = 25 future steps (t0 + 0.2 s ... t0 + 5 s)
with, when the current positions ``ego_xy0`` / ``others_xy0`` are given (recommended), the
current state PREPENDED, so that T = F + 1 and timeline step s is at t0 + s * dt (step 0 is now);
without them T = F and step s is at t0 + (s + 1) * dt. Its ``collision_time_s`` removes the
ambiguity.

Methods (all exact on the hand-built constant-velocity / constant-acceleration scenes of
``tests/test_safety.py``):

- footprints are oriented rectangles; overlap by the separating axis theorem (4 axes), strict:
  boxes that only touch do not overlap; each overlap is also judged for fault
  (`at_fault_profile`: like nuPlan, being run into from behind or cut in on is not the ego's
  fault, running into a leader or changing lanes into a car is);
- TTC at step s: ego and agent are projected forward at their step-s velocities with their
  step-s headings held (nuPlan's assumption) and the first time their rectangles overlap is
  found ANALYTICALLY (swept SAT: on each axis the projected centre distance moves linearly in
  time, so the overlap on that axis is an interval; the boxes overlap on the intersection of
  the 4 intervals). TTC = 0 for boxes already overlapping, inf when they never meet or meet
  after ``horizon_s``. As in nuPlan only collisions the ego would be at fault for count: agents
  whose centre is behind the ego's centre (along the ego's heading) and steps where the ego is
  stopped (< 0.05 m/s) are skipped; rear approaches show in `min_gap` and `max_follower_decel`.
  `ttc_violation` is ``min_ttc < 0.95 s`` (nuPlan's bound); any horizon >= 0.95 s gives the
  same flag (nuPlan projects 1 s), the default 5 s only makes ``min_ttc`` more informative;
- gaps and followers use the road axes (highway: headings are small): an agent is in the ego's
  corridor when |dy| < (w_ego + w_other) / 2; the gap is |dx| - (l_ego + l_other) / 2 (negative
  when the axis-aligned footprints overlap);
- velocities: central differences (one-sided at the ends of each valid run); accelerations:
  second differences at interior steps (exact for piecewise-quadratic positions away from the
  kinks, half the step at a kink); jerk and yaw acceleration: least-squares slope of the
  acceleration / yaw-rate samples over a ``window`` of 5 samples (0.8 s), exact for a linear
  profile; a step of da in acceleration reads as 1.5 da m/s^3 instead of a spike of
  da / (2 dt) (the unfiltered third difference), comparable to the smoothing nuPlan applies.

Comfort bounds (nuPlan, `epgsim.evaluate.comfort.COMFORT_BOUNDS`), all six are computed and all six enter
``comfortable``: longitudinal acceleration in [-4.05, 2.40] m/s^2, |longitudinal jerk| <= 4.13
m/s^3, |jerk| (magnitude of the jerk vector) <= 8.37 m/s^3, |lateral acceleration| <= 4.89
m/s^2, |yaw rate| <= 0.95 rad/s, |yaw acceleration| <= 1.93 rad/s^2. Jerk and yaw acceleration
are third derivatives of positions: 1 mm of position noise reads as about 1 m/s^3.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from epgsim.core import STEP_S
from epgsim.evaluate.comfort import (  # noqa: F401  (part of this module's interface)
    COMFORT_BOUNDS,
    JERK_WINDOW,
    comfort,
    heading_from_motion,
    plan_comfort,
    velocity,
)

TTC_THRESHOLD_S = 0.95  # nuPlan's time-to-collision bound
TTC_HORIZON_S = 5.0
STOPPED_MPS = 0.05  # nuPlan: no TTC while the ego is stopped
SMALL_GAP_M = 2.0

# ----------------------------------------------------------------------------- geometry


def _sat(d, yaw_a, size_a, yaw_b, size_b, *vectors):
    """The 4 SAT axes (A's length and width directions, then B's): R (..., 4), the sum of the two
    boxes' half-extents on each axis, then each vector in ``vectors`` (..., 2) (``d`` first)
    projected on the axes (..., 4). Written out per axis (a box's extent on an axis at angle
    phi to its own length direction is half_l |cos phi| + half_w |sin phi|): elementwise ops on
    the broadcast shapes, no stacked axis matrices."""
    yaw_a, yaw_b = np.asarray(yaw_a, float), np.asarray(yaw_b, float)
    size_a, size_b = np.asarray(size_a, float), np.asarray(size_b, float)
    la, wa = size_a[..., 0] / 2.0, size_a[..., 1] / 2.0
    lb, wb = size_b[..., 0] / 2.0, size_b[..., 1] / 2.0
    ca, sa, cb, sb = np.cos(yaw_a), np.sin(yaw_a), np.cos(yaw_b), np.sin(yaw_b)
    cos_d = np.abs(ca * cb + sa * sb)  # |cos(b - a)|
    sin_d = np.abs(ca * sb - sa * cb)  # |sin(b - a)|
    R = np.stack(np.broadcast_arrays(la + lb * cos_d + wb * sin_d, wa + lb * sin_d + wb * cos_d,
                                     la * cos_d + wa * sin_d + lb, la * sin_d + wa * cos_d + wb), -1)

    def project(vec):
        vec = np.asarray(vec, float)
        x, y = vec[..., 0], vec[..., 1]
        return np.stack(np.broadcast_arrays(x * ca + y * sa, y * ca - x * sa, x * cb + y * sb, y * cb - x * sb), -1)

    proj = [project(v) for v in (d,) + vectors]
    shape = np.broadcast_shapes(R.shape, *(q.shape for q in proj))
    return np.broadcast_to(R, shape), [np.broadcast_to(q, shape) for q in proj]


def oriented_box_overlap(xy_a, yaw_a, size_a, xy_b, yaw_b, size_b) -> np.ndarray:
    """Whether rectangles A and B overlap (separating axis theorem; touching is not overlap).

    xy (..., 2) centre [m], yaw (...) [rad], size (..., 2) length, width [m]; every argument
    broadcasts against the others' leading dims. Returns a bool array of the leading shape.
    """
    d = np.asarray(xy_b, float) - np.asarray(xy_a, float)
    R, (p,) = _sat(d, yaw_a, size_a, yaw_b, size_b)
    return np.all(np.abs(p) < R, axis=-1)


def time_to_overlap(xy_a, yaw_a, size_a, vel_a, xy_b, yaw_b, size_b, vel_b) -> np.ndarray:
    """First time [s] >= 0 at which A and B overlap when both move at constant velocity with
    their headings held (swept SAT, exact); 0 if they overlap now, inf if never. Shapes as
    `oriented_box_overlap`, vel (..., 2) [m/s]."""
    d = np.asarray(xy_b, float) - np.asarray(xy_a, float)
    vr = np.asarray(vel_b, float) - np.asarray(vel_a, float)
    R, (p, q) = _sat(d, yaw_a, size_a, yaw_b, size_b, vr)
    still = np.abs(q) < 1e-12
    qs = np.where(still, 1.0, q)
    t1, t2 = (-R - p) / qs, (R - p) / qs
    inside = np.abs(p) < R
    lo = np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter, leave = lo.max(-1), hi.min(-1)
    hit = (enter < leave) & (leave > 0)
    return np.where(hit, np.maximum(enter, 0.0), np.inf)


# ----------------------------------------------------------------------------- the checks


def _prep(ego_xy, ego_size, others_xy, others_size, others_valid, ego_heading, others_heading, dt):
    ego_xy = np.asarray(ego_xy, float)
    others_xy = np.asarray(others_xy, float)
    T = ego_xy.shape[0]
    if ego_xy.shape != (T, 2):
        raise ValueError(f"ego_xy must be (T, 2), got {ego_xy.shape}")
    if others_xy.ndim != 3 or others_xy.shape[1:] != (T, 2):
        raise ValueError(f"others_xy must be (N, {T}, 2), got {others_xy.shape}")
    N = others_xy.shape[0]
    valid = np.asarray(others_valid, bool)
    if valid.shape != (N, T):
        raise ValueError(f"others_valid must be ({N}, {T}), got {valid.shape}")
    valid = valid & np.isfinite(others_xy).all(-1)
    others_xy = np.where(valid[..., None], others_xy, 0.0)
    others_size = np.asarray(others_size, float).reshape(N, 2)
    ego_size = np.asarray(ego_size, float).reshape(2)
    if ego_heading is None:
        ego_heading = heading_from_motion(velocity(ego_xy, dt))
    ego_heading = np.asarray(ego_heading, float).reshape(T)
    if others_heading is None:
        others_heading = heading_from_motion(velocity(others_xy, dt, valid))
    others_heading = np.asarray(others_heading, float).reshape(N, T)
    return ego_xy, ego_size, others_xy, others_size, valid, ego_heading, others_heading


def overlap_profile(ego_xy, ego_size, others_xy, others_size, others_valid, ego_heading=None,
                    others_heading=None, dt: float = STEP_S) -> np.ndarray:
    """(N, T) bool: agent i's footprint overlaps the ego's at step s (and i is valid there)."""
    e, es, o, os_, v, eh, oh = _prep(ego_xy, ego_size, others_xy, others_size, others_valid,
                                     ego_heading, others_heading, dt)
    hit = oriented_box_overlap(e[None], eh[None], es, o, oh, os_[:, None, :])
    return hit & v


def collision(ego_xy, ego_size, others_xy, others_size, others_valid, ego_heading=None,
              others_heading=None, dt: float = STEP_S) -> tuple[bool, int, int]:
    """(collided, first timeline step with an overlap or -1, index of the agent then or -1;
    the lowest index when several overlap at that step)."""
    hit = overlap_profile(ego_xy, ego_size, others_xy, others_size, others_valid, ego_heading,
                          others_heading, dt)
    return _first_overlap(hit)


def _first_overlap(hit: np.ndarray) -> tuple[bool, int, int]:
    """`collision`'s result from an `overlap_profile`."""
    steps = np.flatnonzero(hit.any(axis=0))
    if steps.size == 0:
        return False, -1, -1
    s = int(steps[0])
    return True, s, int(np.flatnonzero(hit[:, s])[0])


def at_fault_profile(ego_xy, ego_size, others_xy, others_size, others_valid, ego_heading=None,
                     others_heading=None, dt: float = STEP_S, ego_vel=None, others_vel=None) -> np.ndarray:
    """(N, T) bool: an overlap with agent i STARTS at step s and the ego is at fault for it.

    In the spirit of nuPlan's at-fault collisions, with the road axes (x along the road): never
    while the ego is stopped (< 0.05 m/s); otherwise the boxes met on one axis (`_lateral_contact`:
    the axis on which they came to overlap last) -- longitudinally (a rear-end: the ego is at fault when the agent's centre is
    ahead of its own, i.e. the ego ran into it; being run into from behind is not its fault) or
    laterally (side by side: the ego is at fault when it moves towards the agent at least as
    fast, sideways, as the agent moves towards it: its own lane change, not the agent's cut-in).
    """
    e, es, o, os_, v, eh, oh = _prep(ego_xy, ego_size, others_xy, others_size, others_valid,
                                     ego_heading, others_heading, dt)
    hit = oriented_box_overlap(e[None], eh[None], es, o, oh, os_[:, None, :]) & v
    return _at_fault(hit, e, es, o, os_, v, dt, ego_vel, others_vel)


def _at_fault(hit, e, es, o, os_, v, dt, ego_vel, others_vel) -> np.ndarray:
    """`at_fault_profile` from its overlap profile ``hit`` (..., N, T) and `_prep`'s arrays:
    e (..., T, 2), o (..., N, T, 2), v (..., N, T), os_ (N, 2); leading dims (plans) broadcast."""
    start = hit & ~np.concatenate([np.zeros(hit.shape[:-1] + (1,), bool), hit[..., :-1]], axis=-1)
    ev = velocity(e, dt) if ego_vel is None else np.asarray(ego_vel, float).reshape(e.shape)
    ov = velocity(o, dt, v) if others_vel is None else np.asarray(others_vel, float).reshape(o.shape)
    ev = np.where(np.isfinite(ev), ev, 0.0)
    ov = np.where(np.isfinite(ov), ov, 0.0)
    dx = o[..., 0] - e[..., None, :, 0]
    dy = o[..., 1] - e[..., None, :, 1]
    pen_lon = (es[0] + os_[:, None, 0]) / 2.0 - np.abs(dx)
    pen_lat = (es[1] + os_[:, None, 1]) / 2.0 - np.abs(dy)
    side = np.where(dy >= 0.0, 1.0, -1.0)
    ego_towards = ev[..., None, :, 1] * side
    agent_towards = -ov[..., 1] * side
    fault = np.where(_lateral_contact(pen_lon, pen_lat, v), ego_towards >= agent_towards, dx > 0.0)
    moving = np.hypot(ev[..., 0], ev[..., 1]) >= STOPPED_MPS
    return start & fault & moving[..., None, :]


def _lateral_contact(pen_lon: np.ndarray, pen_lat: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(..., N, T) bool: the boxes met side by side (else end to end) at step s. The axis on
    which the footprints came to overlap LAST between steps s - 1 and s: with the penetrations
    changing linearly over the step, the one that crossed 0 later (an axis already overlapping
    at s - 1 is not the contact axis). Without a valid step s - 1 (s = 0, or the agent just
    appeared), the axis of the smaller penetration. The penetration alone misjudges fast
    rear-ends: closing at 25 m/s, 5 m of length overlap in one step outweigh 2 m of width."""
    prev_lon = np.concatenate([np.full(pen_lon.shape[:-1] + (1,), np.nan), pen_lon[..., :-1]], -1)
    prev_lat = np.concatenate([np.full(pen_lat.shape[:-1] + (1,), np.nan), pen_lat[..., :-1]], -1)
    prev_ok = np.concatenate([np.zeros(valid.shape[:-1] + (1,), bool), valid[..., :-1]], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        # fraction of the step at which each penetration crossed 0 (> 1: not yet; < 0: before)
        f_lon = np.where(prev_lon > 0.0, -np.inf, -prev_lon / (pen_lon - prev_lon))
        f_lat = np.where(prev_lat > 0.0, -np.inf, -prev_lat / (pen_lat - prev_lat))
    timed = prev_ok & np.isfinite(prev_lon) & np.isfinite(prev_lat) & ~((prev_lon > 0.0) & (prev_lat > 0.0))
    return np.where(timed, f_lat > f_lon, pen_lat < pen_lon)


def ttc_profile(ego_xy, ego_size, others_xy, others_size, others_valid, ego_heading=None,
                others_heading=None, dt: float = STEP_S, ego_vel=None, others_vel=None,
                horizon_s: float = TTC_HORIZON_S, front_only: bool = True) -> np.ndarray:
    """(N, T) [s] time to collision with agent i projected from step s (module docstring);
    inf where none within ``horizon_s``, where i is invalid, or (``front_only``) where i's
    centre is behind the ego's or the ego is stopped."""
    e, es, o, os_, v, eh, oh = _prep(ego_xy, ego_size, others_xy, others_size, others_valid,
                                     ego_heading, others_heading, dt)
    ev = velocity(e, dt) if ego_vel is None else np.asarray(ego_vel, float).reshape(e.shape)
    ov = velocity(o, dt, v) if others_vel is None else np.asarray(others_vel, float).reshape(o.shape)
    return _ttc(e, eh, es, ev, o, oh, os_, ov, v, horizon_s, front_only)


def _ttc(e, eh, es, ev, o, oh, os_, ov, v, horizon_s: float, front_only: bool) -> np.ndarray:
    """`ttc_profile` from `_prep`'s arrays and the velocities: e (..., T, 2), eh (..., T),
    ev (..., T, 2), o / ov (..., N, T, 2), oh / v (..., N, T), os_ (N, 2) -> (..., N, T)."""
    ok = v & np.isfinite(ov).all(-1) & np.isfinite(ev).all(-1)[..., None, :]
    ev0 = np.where(np.isfinite(ev), ev, 0.0)
    ov0 = np.where(ok[..., None], ov, 0.0)
    ttc = time_to_overlap(e[..., None, :, :], eh[..., None, :], es, ev0[..., None, :, :], o, oh,
                          os_[:, None, :], ov0)
    if front_only:
        u = np.stack([np.cos(eh), np.sin(eh)], -1)  # (..., T, 2)
        ahead = ((o - e[..., None, :, :]) * u[..., None, :, :]).sum(-1) > 0.0
        moving = np.hypot(ev0[..., 0], ev0[..., 1]) >= STOPPED_MPS
        ok &= ahead & moving[..., None, :]
    return np.where(ok & (ttc <= horizon_s), ttc, np.inf)


def min_ttc(*args, **kw) -> float:
    """Smallest entry of `ttc_profile` (same arguments) [s]; inf when none."""
    t = ttc_profile(*args, **kw)
    return float(t.min()) if t.size else float("inf")


def ttc_violation(min_ttc_s: float, threshold_s: float = TTC_THRESHOLD_S) -> bool:
    """nuPlan: the plan violates the TTC bound when its minimum TTC is below ``threshold_s``."""
    return bool(min_ttc_s < threshold_s)


def _corridor(e, es, o, os_, v):
    dx = o[..., 0] - e[..., None, :, 0]
    dy = o[..., 1] - e[..., None, :, 1]
    inside = v & (np.abs(dy) < (es[1] + os_[:, None, 1]) / 2.0)
    return dx, inside


def _gaps(e, es, o, os_, v) -> np.ndarray:
    """`gap_profile` from `_prep`'s arrays (leading dims broadcast) -> (..., N, T)."""
    dx, inside = _corridor(e, es, o, os_, v)
    return np.where(inside, np.abs(dx) - (es[0] + os_[:, None, 0]) / 2.0, np.inf)


def _follower_decel(e, es, o, os_, v, dt: float) -> np.ndarray:
    """`max_follower_decel` from `_prep`'s arrays: (...) [m/s^2] over the agents and steps."""
    lead = o.shape[:-3]
    if e.shape[-2] < 3 or o.shape[-3] == 0:
        return np.zeros(lead)
    dx, inside = _corridor(e, es, o, os_, v)
    x = o[..., 0]
    acc = (x[..., 2:] - 2.0 * x[..., 1:-1] + x[..., :-2]) / (dt * dt)
    ok = v[..., 2:] & v[..., 1:-1] & v[..., :-2] & inside[..., 1:-1] & (dx[..., 1:-1] < 0.0)
    return np.maximum(0.0, np.where(ok, -acc, -np.inf).max(axis=(-2, -1)))


def gap_profile(ego_xy, ego_size, others_xy, others_size, others_valid, dt: float = STEP_S) -> np.ndarray:
    """(N, T) [m] bumper-to-bumper gap |dx| - (l_ego + l_i) / 2 to agent i in the ego's corridor
    (|dy| < (w_ego + w_i) / 2), ahead or behind; inf where i is out of the corridor or invalid."""
    e, es, o, os_, v, _, _ = _prep(ego_xy, ego_size, others_xy, others_size, others_valid,
                                   np.zeros(len(ego_xy)), np.zeros(np.shape(others_valid)), dt)
    return _gaps(e, es, o, os_, v)


def min_gap(ego_xy, ego_size, others_xy, others_size, others_valid, dt: float = STEP_S) -> float:
    """Smallest entry of `gap_profile` [m] (negative: footprints overlap); inf when none."""
    g = gap_profile(ego_xy, ego_size, others_xy, others_size, others_valid, dt)
    return float(g.min()) if g.size else float("inf")


def max_follower_decel(ego_xy, ego_size, others_xy, others_size, others_valid, dt: float = STEP_S) -> float:
    """Largest deceleration [m/s^2, >= 0] of any agent behind the ego (centre dx < 0) in its
    corridor: minus the second difference of the agent's x at interior steps where it and both
    neighbours are valid. 0 when there is no follower or none brakes."""
    e, es, o, os_, v, _, _ = _prep(ego_xy, ego_size, others_xy, others_size, others_valid,
                                   np.zeros(len(ego_xy)), np.zeros(np.shape(others_valid)), dt)
    return float(_follower_decel(e, es, o, os_, v, dt))


def first_time_beyond(x_m, t_s, limit_m: float) -> float | None:
    """The first time [s] of ``t_s`` (T,) at which ``x_m`` (T,) [m] exceeds ``limit_m`` (the ego
    past the road's end: what follows is off the road), or None."""
    past = np.flatnonzero(np.asarray(x_m, float) > limit_m)
    return float(np.asarray(t_s, float)[past[0]]) if past.size else None


def progress(ego_xy, ego_xy0=None) -> float:
    """Distance [m] along x from the current position ``ego_xy0`` (else the first row) to the
    last row of ``ego_xy`` (T, 2)."""
    ego_xy = np.asarray(ego_xy, float)
    x0 = ego_xy[0, 0] if ego_xy0 is None else float(np.asarray(ego_xy0, float)[0])
    return float(ego_xy[-1, 0] - x0)


# ----------------------------------------------------------------------------- one plan


@dataclass(frozen=True)
class PlanSafety:
    """Every check of this module for one plan (`plan_safety`), times from t0 [s].

    collided: the ego's footprint overlaps an agent's at some step; collision_step: the first
    such timeline step (-1 when none); collision_time_s (NaN when none); collision_with: that
    agent's index (-1 when none); at_fault_collision and at_fault_collision_time_s
    (`at_fault_profile`; NaN when none); min_ttc_s (inf when no conflict) and ttc_violation
    (below `TTC_THRESHOLD_S`); min_gap_m: the smallest bumper gap in the ego's corridor (inf
    when none) and small_gap (below `SMALL_GAP_M`); max_follower_decel_mps2: the largest
    deceleration forced on a follower; progress_m: along x; comfortable and comfort
    (`comfort`'s values by name).
    """

    collided: bool
    collision_step: int
    collision_time_s: float
    collision_with: int
    at_fault_collision: bool
    at_fault_collision_time_s: float
    min_ttc_s: float
    ttc_violation: bool
    min_gap_m: float
    small_gap: bool
    max_follower_decel_mps2: float
    progress_m: float
    comfortable: bool
    comfort: dict

    def to_dict(self) -> dict:
        """JSON-ready, the fields in their order (``comfort`` copied)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["comfort"] = dict(self.comfort)
        return out


def _heading_on(heading, F: int, T: int, lead: tuple) -> np.ndarray | None:
    if heading is None:
        return None
    h = np.asarray(heading, float)
    if h.shape == lead + (T,):
        return h
    if h.shape == lead + (F,) and T == F + 1:  # current heading taken as the first future one
        return np.concatenate([h[..., :1], h], axis=-1)
    raise ValueError(f"heading must be {lead + (F,)} or {lead + (T,)}, got {h.shape}")


def plan_safety(ego_future, ego_size, others_future, others_size, others_valid, *,
                ego_xy0=None, others_xy0=None, ego_v0=None, others_v0=None,
                ego_heading=None, others_heading=None, dt: float = STEP_S,
                ttc_threshold_s: float = TTC_THRESHOLD_S, ttc_horizon_s: float = TTC_HORIZON_S) -> PlanSafety:
    """Every check of this module for one plan.

    ego_future (F, 2), others_future (N, F, 2), others_valid (N, F) at t0 + dt ... t0 + F dt;
    ego_xy0 (2,), others_xy0 (N, 2): current positions, prepended (others NaN = absent now);
    ego_v0 (2,), others_v0 (N, 2): current velocities, used for the TTC at step 0 instead of the
    forward difference (NaN rows fall back to it); headings (F,) / (N, F) or on the full
    timeline, else derived from the motion.

    Returns a `PlanSafety`.
    """
    ego_future = np.asarray(ego_future, float)
    others_future = np.asarray(others_future, float)
    F = ego_future.shape[0]
    N = others_future.shape[0]
    return plan_safety_batch(
        ego_future[None], ego_size, others_future.reshape(1, N, F, 2), others_size,
        np.asarray(others_valid, bool).reshape(N, F), ego_xy0=ego_xy0, others_xy0=others_xy0, ego_v0=ego_v0,
        others_v0=others_v0, ego_heading=None if ego_heading is None else np.asarray(ego_heading, float)[None],
        others_heading=None if others_heading is None else np.asarray(others_heading, float)[None], dt=dt,
        ttc_threshold_s=ttc_threshold_s, ttc_horizon_s=ttc_horizon_s)[0]


def plan_safety_batch(ego_future, ego_size, others_future, others_size, others_valid, *,
                      ego_xy0=None, others_xy0=None, ego_v0=None, others_v0=None,
                      ego_heading=None, others_heading=None, dt: float = STEP_S,
                      ttc_threshold_s: float = TTC_THRESHOLD_S, ttc_horizon_s: float = TTC_HORIZON_S,
                      ego_comfort: list[dict] | None = None) -> list[PlanSafety]:
    """`plan_safety` for K plans of one ego among the same N agents, in one vectorised pass
    (identical results): ego_future (K, F, 2), others_future (K, N, F, 2) (each plan its own
    futures of the agents), others_valid (N, F) or (K, N, F), headings (K, F) / (K, N, F) or on
    the full timeline; ego_size, others_size, ego_xy0, others_xy0, ego_v0 and others_v0 as in
    `plan_safety` (the present is the same for every plan). ``ego_comfort``: the plans'
    `plan_comfort`, when already known (a plan's comfort depends on its path alone, and the
    closed loop scores each path on several futures). Returns one `PlanSafety` per plan."""
    ego_future = np.asarray(ego_future, float)
    others_future = np.asarray(others_future, float)
    K, F = ego_future.shape[:2]
    N = others_future.shape[1]
    if ego_future.shape != (K, F, 2) or others_future.shape != (K, N, F, 2):
        raise ValueError(f"ego_future must be (K, F, 2) and others_future (K, N, F, 2), got "
                         f"{ego_future.shape} and {others_future.shape}")
    if (ego_xy0 is None) != (others_xy0 is None) and N > 0:
        raise ValueError("give both ego_xy0 and others_xy0, or neither")
    current = ego_xy0 is not None
    if current and others_xy0 is None:  # no agents
        others_xy0 = np.zeros((0, 2))
    es = np.asarray(ego_size, float).reshape(2)
    os_ = np.asarray(others_size, float).reshape(N, 2)
    e = ego_future if not current else np.concatenate(
        [np.broadcast_to(np.asarray(ego_xy0, float).reshape(1, 1, 2), (K, 1, 2)), ego_future], axis=1)
    o = others_future if not current else np.concatenate(
        [np.broadcast_to(np.asarray(others_xy0, float).reshape(1, N, 1, 2), (K, N, 1, 2)), others_future], axis=2)
    v = np.broadcast_to(np.asarray(others_valid, bool), (K, N, F))
    if current:
        v0 = np.isfinite(o[0, :, 0]).all(-1) if N else np.zeros(0, bool)
        v = np.concatenate([np.broadcast_to(v0[None, :, None], (K, N, 1)), v], axis=2)
    T = e.shape[1]
    eh = _heading_on(ego_heading, F, T, (K,))
    oh = _heading_on(others_heading, F, T, (K, N))
    v = v & np.isfinite(o).all(-1)
    o = np.where(v[..., None], o, 0.0)

    ev = velocity(e, dt)  # (K, T, 2)
    ov = velocity(o, dt, v)  # (K, N, T, 2)
    if current and ego_v0 is not None:
        ev[:, 0] = np.asarray(ego_v0, float).reshape(2)
    if current and others_v0 is not None and N:
        ov0 = np.asarray(others_v0, float).reshape(N, 2)
        use = np.isfinite(ov0).all(-1)[None] & v[:, :, 0]
        ov[:, :, 0] = np.where(use[..., None], ov0[None], ov[:, :, 0])
    if eh is None:
        eh = heading_from_motion(ev)
    if oh is None:
        oh = heading_from_motion(ov)

    # one overlap profile for the collision and its fault
    # the ego (K, 1, T, ...) against the agents (K, N, T, ...)
    hit = oriented_box_overlap(e[:, None], eh[:, None], es, o, oh, os_[None, :, None, :]) & v
    fault = _at_fault(hit, e, es, o, os_, v, dt, ev, ov)
    ttc = _ttc(e, eh, es, ev, o, oh, os_, ov, v, ttc_horizon_s, front_only=True)
    gap = _gaps(e, es, o, os_, v)
    follow = _follower_decel(e, es, o, os_, v, dt)
    offset = 0 if current else 1
    x0 = e[:, 0, 0] if not current else np.full(K, float(np.asarray(ego_xy0, float).reshape(2)[0]))
    out = []
    for k in range(K):
        collided, step, with_i = _first_overlap(hit[k])
        fault_steps = np.flatnonzero(fault[k].any(axis=0))
        t_ttc = float(ttc[k].min()) if ttc[k].size else float("inf")
        g = float(gap[k].min()) if gap[k].size else float("inf")
        cf = dict(ego_comfort[k]) if ego_comfort is not None else comfort(e[k], dt, eh[k] if ego_heading is not None else None)
        out.append(PlanSafety(
            collided=collided,
            collision_step=step,
            collision_time_s=float((step + offset) * dt) if collided else float("nan"),
            collision_with=with_i,
            at_fault_collision=bool(fault_steps.size),
            at_fault_collision_time_s=float((fault_steps[0] + offset) * dt) if fault_steps.size else float("nan"),
            min_ttc_s=t_ttc,
            ttc_violation=ttc_violation(t_ttc, ttc_threshold_s),
            min_gap_m=g,
            small_gap=bool(g < SMALL_GAP_M),
            max_follower_decel_mps2=float(follow[k]),
            progress_m=float(ego_future[k, -1, 0] - x0[k]),
            comfortable=cf["comfortable"],
            comfort=cf,
        ))
    return out
