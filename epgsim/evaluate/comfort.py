"""Kinematics of recorded paths and the comfort of the ego's: velocities, headings, nuPlan's comfort bounds.

Pure numpy, world frame and units of `epgsim.core`; the methods are described in
`epgsim.evaluate.safety`'s docstring (finite differences, windowed slopes for jerk and yaw
acceleration).
"""

from __future__ import annotations

import numpy as np

from epgsim.core import STEP_S

HEADING_MIN_SPEED_MPS = 0.5  # below it a derived heading holds its last value
JERK_WINDOW = 5

#: nuPlan's comfort bounds: name -> (low, high)
COMFORT_BOUNDS: dict[str, tuple[float, float]] = {
    "lon_acc": (-4.05, 2.40),  # [m/s^2]
    "lon_jerk": (-4.13, 4.13),  # [m/s^3]
    "jerk": (0.0, 8.37),  # magnitude [m/s^3]
    "lat_acc": (-4.89, 4.89),  # [m/s^2]
    "yaw_rate": (-0.95, 0.95),  # [rad/s]
    "yaw_acc": (-1.93, 1.93),  # [rad/s^2]
}
_EPS = 1e-9  # slack on the comfort bounds for floating-point noise


# ----------------------------------------------------------------------------- kinematics


def velocity(xy: np.ndarray, dt: float = STEP_S, valid: np.ndarray | None = None) -> np.ndarray:
    """(..., T, 2) [m/s] from (..., T, 2) positions: central differences, one-sided where only
    one neighbour is valid, NaN where neither is (or the point itself is invalid)."""
    xy = np.asarray(xy, float)
    T = xy.shape[-2]
    v_ok = np.ones(xy.shape[:-1], bool) if valid is None else np.asarray(valid, bool)
    out = np.full(xy.shape, np.nan)
    if T < 2:
        return out
    xy = np.where(v_ok[..., None], xy, 0.0)
    fwd = np.full(xy.shape, np.nan)  # (p[s+1] - p[s]) / dt
    bwd = np.full(xy.shape, np.nan)  # (p[s] - p[s-1]) / dt
    step_ok = v_ok[..., 1:] & v_ok[..., :-1]
    d = (xy[..., 1:, :] - xy[..., :-1, :]) / dt
    fwd[..., :-1, :] = np.where(step_ok[..., None], d, np.nan)
    bwd[..., 1:, :] = np.where(step_ok[..., None], d, np.nan)
    has_f, has_b = np.isfinite(fwd[..., 0]), np.isfinite(bwd[..., 0])
    out = np.where((has_f & has_b)[..., None], (fwd + bwd) / 2.0, out)
    out = np.where((has_f & ~has_b)[..., None], fwd, out)
    out = np.where((~has_f & has_b)[..., None], bwd, out)
    return np.where(v_ok[..., None], out, np.nan)


def heading_from_motion(vel: np.ndarray, min_speed: float = HEADING_MIN_SPEED_MPS) -> np.ndarray:
    """(..., T) [rad] direction of (..., T, 2) velocities; where the speed is below
    ``min_speed`` (or NaN) the last good heading is held (the first good one before it; 0 = along
    the road when there is none)."""
    vel = np.asarray(vel, float)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    good = np.isfinite(speed) & (speed >= min_speed)
    raw = np.arctan2(np.where(good, vel[..., 1], 0.0), np.where(good, vel[..., 0], 1.0))
    T = raw.shape[-1]
    if T == 0:
        return raw
    idx = np.where(good, np.arange(T), -1)
    idx = np.maximum.accumulate(idx, axis=-1)
    first = np.argmax(good, axis=-1)[..., None]  # 0 when none is good -> raw[0] = 0
    idx = np.where(idx < 0, first, idx)
    return np.take_along_axis(raw, idx, axis=-1)


def _slope(a: np.ndarray, dt: float, window: int = JERK_WINDOW) -> np.ndarray:
    """Least-squares slope [unit / s] of samples dt apart over a sliding window (last axis);
    (..., n - w + 1) with w = min(window, n); empty when n < 2."""
    a = np.asarray(a, float)
    n = a.shape[-1]
    if n < 2:
        return np.zeros(a.shape[:-1] + (0,))
    w = max(2, min(int(window), n))
    i = np.arange(w) - (w - 1) / 2.0
    win = np.lib.stride_tricks.sliding_window_view(a, w, axis=-1)
    return (win @ i) / float(i @ i) / dt


def comfort(ego_xy, dt: float = STEP_S, ego_heading=None, window: int = JERK_WINDOW) -> dict:
    """Comfort of the ego path (T, 2) (prepend the current position for the first step).

    Accelerations at the T - 2 interior steps (second differences), split along / across the
    heading (given (T,), else the direction of the central-difference velocity); jerk and yaw
    acceleration as windowed slopes (module docstring); yaw rate from heading differences.
    Returns lon_acc_min, lon_acc_max, lon_jerk_max, jerk_max, lat_acc_max, yaw_rate_max,
    yaw_acc_max (maxima of absolute values; 0 when too short to compute) and ``comfortable``
    (every bound of `COMFORT_BOUNDS` met).
    """
    p = np.asarray(ego_xy, float)
    T = p.shape[0]
    z = np.zeros(0)
    if T >= 3:
        acc = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / (dt * dt)  # (T-2, 2) at steps 1..T-2
        if ego_heading is None:
            h = heading_from_motion((p[2:] - p[:-2]) / (2.0 * dt))
            h_all = h
        else:
            h_all = np.asarray(ego_heading, float).reshape(T)
            h = h_all[1:-1]
        c, s = np.cos(h), np.sin(h)
        lon = acc[:, 0] * c + acc[:, 1] * s
        lat = acc[:, 1] * c - acc[:, 0] * s
        lon_jerk = _slope(lon, dt, window)
        jerk = np.hypot(_slope(acc[:, 0], dt, window), _slope(acc[:, 1], dt, window))
        yaw_rate = np.diff(np.unwrap(h_all)) / dt
        yaw_acc = _slope(yaw_rate, dt, window)
    else:
        lon = lat = lon_jerk = jerk = yaw_rate = yaw_acc = z

    def amax(a):
        return float(np.abs(a).max()) if a.size else 0.0

    out = {
        "lon_acc_min": float(lon.min()) if lon.size else 0.0,
        "lon_acc_max": float(lon.max()) if lon.size else 0.0,
        "lon_jerk_max": amax(lon_jerk),
        "jerk_max": amax(jerk),
        "lat_acc_max": amax(lat),
        "yaw_rate_max": amax(yaw_rate),
        "yaw_acc_max": amax(yaw_acc),
    }
    b = COMFORT_BOUNDS
    out["comfortable"] = bool(
        b["lon_acc"][0] - _EPS <= out["lon_acc_min"]
        and out["lon_acc_max"] <= b["lon_acc"][1] + _EPS
        and out["lon_jerk_max"] <= b["lon_jerk"][1] + _EPS
        and out["jerk_max"] <= b["jerk"][1] + _EPS
        and out["lat_acc_max"] <= b["lat_acc"][1] + _EPS
        and out["yaw_rate_max"] <= b["yaw_rate"][1] + _EPS
        and out["yaw_acc_max"] <= b["yaw_acc"][1] + _EPS
    )
    return out


def plan_comfort(ego_future, ego_xy0=None, dt: float = STEP_S) -> list[dict]:
    """`comfort` of each of K plans (K, F, 2), on `plan_safety_batch`'s timeline (``ego_xy0``,
    the current position, prepended when given; headings from the motion): its ``comfort``."""
    ego_future = np.asarray(ego_future, float)
    if ego_xy0 is not None:
        x0 = np.broadcast_to(np.asarray(ego_xy0, float).reshape(1, 1, 2), (len(ego_future), 1, 2))
        ego_future = np.concatenate([x0, ego_future], axis=1)
    return [comfort(p, dt) for p in ego_future]
