"""Prediction-error metrics: pure functions of arrays (numpy), with validity masks.

Shapes: pred, future (B, N, F, 2) [m]; valid (B, N, F) bool -- which (agent, step) points count
(padding, the ego and unobserved steps are False). F = 25 steps at 0.2 s, so horizon k s is step
index 5k - 1.
"""

from __future__ import annotations

import numpy as np

from epgsim.core import STEP_S

STEPS_PER_S = round(1 / STEP_S)
HORIZONS_S = (1, 2, 3, 4, 5)


def displacement(pred: np.ndarray, future: np.ndarray) -> np.ndarray:
    """(B, N, F) Euclidean error [m]."""
    return np.linalg.norm(np.asarray(pred, float) - np.asarray(future, float), axis=-1)


def ade(err: np.ndarray, valid: np.ndarray) -> float:
    """Mean displacement over every valid (agent, step) point; NaN when none."""
    n = valid.sum()
    return float(err[valid].sum() / n) if n else float("nan")


def fde_at(err: np.ndarray, valid: np.ndarray, seconds: int) -> float:
    """Mean displacement at horizon ``seconds`` over agents valid at that step."""
    k = seconds * STEPS_PER_S - 1
    v = valid[..., k]
    return float(err[..., k][v].mean()) if v.any() else float("nan")


def rmse_at(err: np.ndarray, valid: np.ndarray, seconds: int) -> float:
    """sqrt(mean squared displacement) at horizon ``seconds`` (CS-LSTM / PiP convention)."""
    k = seconds * STEPS_PER_S - 1
    v = valid[..., k]
    return float(np.sqrt((err[..., k][v] ** 2).mean())) if v.any() else float("nan")


def summary(err: np.ndarray, valid: np.ndarray) -> dict:
    """ADE, FDE and RMSE at 1..5 s, and the number of agents and points that count."""
    return {
        "ade": ade(err, valid),
        "fde_s": {str(k): fde_at(err, valid, k) for k in HORIZONS_S},
        "rmse_s": {str(k): rmse_at(err, valid, k) for k in HORIZONS_S},
        "agents": int(valid.any(axis=-1).sum()),
        "points": int(valid.sum()),
    }


def error_by_step(err: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(F,) mean displacement per future step (for error-versus-horizon plots)."""
    n = valid.sum(axis=tuple(range(valid.ndim - 1)))
    s = np.where(valid, err, 0.0).sum(axis=tuple(range(valid.ndim - 1)))
    return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def plan_effect_mask(future_valid: np.ndarray, agent_mask: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(B, N, F) bool: the points a plan effect is measured on in a batch of decision groups
    (``ref`` (B,): each window's group reference; the windows of a group share their agents in
    one order): valid in window i and in ref[i], real agents, not the ego (row 0), not a
    reference window itself. The mask of `epgsim.predict.base.plan_effect_loss`."""
    m = future_valid & future_valid[ref] & (agent_mask & agent_mask[ref])[..., None]
    m[:, 0] = False
    return m & (ref != np.arange(ref.shape[0]))[:, None, None]


def plan_effect_error(pred: np.ndarray, future: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(error, true effect), each (B, N, F) [m]: ``|(pred - pred[ref]) - (future - future[ref])|``
    and ``|future - future[ref]|`` (mask them with `plan_effect_mask`)."""
    true = future - future[ref]
    return np.linalg.norm((pred - pred[ref]) - true, axis=-1), np.linalg.norm(true, axis=-1)
