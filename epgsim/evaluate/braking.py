"""The braking-leader check of the plan check (scenario ``scoring.braking_check``).

A predictor that has learnt how traffic usually goes tends to forecast a braking vehicle easing
off its braking, and constant velocity forecasts no braking at all. When the braking goes on,
a plan that the forecast judged safe can run up on the vehicle (seed 103 of the default
scenario, 49-55 s: the leader braked at about 1 m/s^2 for 6 s; both forecasts had it braking
less, and ``accelerate`` was chosen at every decision while its true TTC fell to 0.2 s).

The check: for the plan check only, every agent of the predictors' window that is AHEAD of the
ego (local x > 0 now) and braking in its observed history (fitted longitudinal acceleration
below ``-BRAKING_MIN_MPS2``) is held to no more than its constant-deceleration extrapolation:
its forecast x becomes min(forecast x, x0 + v0 t + a t^2 / 2 until it stops); y stays as
forecast. The predictions themselves (and every prediction error) are unchanged. The perceived
vehicles outside the window (`epgsim.perception.OutsideWindow`) have no history here and stay at
constant velocity.

Motion from the history: a least-squares quadratic in time through the agent's last
``FIT_STEPS`` observed x (all of them valid, else no estimate), its slope and curvature at the
last step (v0 = c1, a = 2 c2); x0 is the last observed x. Local frame, metres, seconds.
"""

from __future__ import annotations

import numpy as np

#: the fit's length: 6 points at 5 Hz, 1 s
FIT_STEPS = 6
#: a vehicle counts as braking below -this fitted acceleration [m/s^2]
BRAKING_MIN_MPS2 = 0.5
#: fitted decelerations are clipped to this [m/s^2] (SUMO's emergency deceleration is 9)
MAX_DECEL_MPS2 = 9.0


def observed_motion(history: np.ndarray, history_valid: np.ndarray, dt_s: float,
                    steps: int = FIT_STEPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Longitudinal speed and acceleration at the last observed step.

    history (N, T, 2) [m], history_valid (N, T) -> (v0 (N,) [m/s], a (N,) [m/s^2], ok (N,)):
    ok where the last ``steps`` steps are all valid; v0 and a are 0 elsewhere."""
    x = np.asarray(history, float)[:, -steps:, 0]
    ok = np.asarray(history_valid, bool)[:, -steps:].all(axis=1)
    tau = dt_s * np.arange(-(steps - 1), 1)  # the last step at 0
    vander = np.stack([np.ones(steps), tau, tau ** 2], axis=1)  # (steps, 3)
    coef = np.linalg.pinv(vander) @ np.where(ok[:, None], x, 0.0).T  # (3, N)
    return np.where(ok, coef[1], 0.0), np.where(ok, 2.0 * coef[2], 0.0), ok


def braking_bound(x0: np.ndarray, v0: np.ndarray, a: np.ndarray, n_future: int, dt_s: float) -> np.ndarray:
    """x [m] at t = dt .. n_future * dt of constant deceleration ``a`` (< 0) from ``x0``, ``v0``
    (N,), stopping at speed 0 (a vehicle with v0 <= 0 stays at x0) -> (N, n_future)."""
    t = dt_s * np.arange(1, n_future + 1)[None, :]
    v0 = np.maximum(np.asarray(v0, float), 0.0)[:, None]
    a = np.minimum(np.asarray(a, float), -1e-9)[:, None]
    t_stop = -v0 / a
    tt = np.minimum(t, t_stop)
    return np.asarray(x0, float)[:, None] + v0 * tt + 0.5 * a * tt ** 2


def braking_bounds(history: np.ndarray, history_valid: np.ndarray, n_future: int,
                   dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The braking agents ahead of the window in ``history`` (N, T, 2), ``history_valid``
    (N, T) (module docstring; agent 0, the ego, never) and their constant-deceleration bounds:
    (indices (M,), x bounds (M, n_future) [m]). Depends on the window only: one per decision."""
    v0, a, ok = observed_motion(history, history_valid, dt_s)
    x0 = np.asarray(history, float)[:, -1, 0]
    braking = ok & (x0 > 0.0) & (a < -BRAKING_MIN_MPS2)
    braking[0] = False
    idx = np.flatnonzero(braking)
    return idx, braking_bound(x0[idx], v0[idx], np.maximum(a[idx], -MAX_DECEL_MPS2), n_future, dt_s)


def apply_bounds(future: np.ndarray, idx: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """``future`` (K, N, F, 2) [m] with agents ``idx`` held to x <= ``bound`` (M, F); a new array."""
    out = np.array(future, float, copy=True)
    if idx.size:
        x = out[..., 0]  # a view: (K, N, F)
        x[:, idx] = np.minimum(x[:, idx], bound[None])
    return out


def hold_to_braking(history: np.ndarray, history_valid: np.ndarray, future: np.ndarray,
                    dt_s: float) -> np.ndarray:
    """The forecasts ``future`` (K, N, F, 2) [m] of the agents in ``history`` (N, T, 2),
    ``history_valid`` (N, T), with the braking agents ahead held to their constant-deceleration
    bound (module docstring): `braking_bounds` then `apply_bounds`. A new array."""
    return apply_bounds(future, *braking_bounds(history, history_valid, np.shape(future)[2], dt_s))
