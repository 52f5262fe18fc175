"""The `Predictor` seam, its implementations' wrappers, batching, the training loss and ADE/FDE.

Numpy at the boundary: a predictor takes ONE window (an `epgsim.data.windows.Window`, or any
mapping / object with ``history`` (N, 16, 2), ``history_valid`` (N, 16) and ``category`` (N,))
and K candidate ego plans (K, 25, 2) [m] in the window's local frame, and returns the future
positions of all N agents under each plan, (K, N, 25, 2) [m] float64, same frame. Row 0 (the
ego) is the plan itself: the ego is not predicted.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from epgsim.core import N_FUTURE, STEP_S
from epgsim.predict.baselines import CV_ACCEL_NOISE_MPS2, CV_POS_NOISE_M, constant_velocity_kalman

WINDOW_INPUTS = ("history", "history_valid", "category")


@runtime_checkable
class Predictor(Protocol):
    def predict(self, window, plans: np.ndarray) -> np.ndarray:
        """window (module docstring), plans (K, 25, 2) -> (K, N, 25, 2) float64."""
        ...


def _field(window, name: str):
    if isinstance(window, Mapping):
        if name not in window:
            raise KeyError(f"window has no {name!r}")
        return window[name]
    if not hasattr(window, name):
        raise AttributeError(f"window has no {name!r}")
    return getattr(window, name)


def window_arrays(window) -> dict[str, np.ndarray]:
    """The model inputs of one window as checked numpy arrays: history (N, T, 2) float,
    history_valid (N, T) bool, category (N,) int64 and agent_mask (N,) bool (all True unless
    the window carries one)."""
    history = np.asarray(_field(window, "history"), dtype=float)
    if history.ndim != 3 or history.shape[-1] != 2:
        raise ValueError(f"history must be (N, T, 2), got {history.shape}")
    n, t = history.shape[:2]
    valid = np.asarray(_field(window, "history_valid"), dtype=bool)
    category = np.asarray(_field(window, "category")).astype(np.int64)
    if valid.shape != (n, t) or category.shape != (n,):
        raise ValueError(f"history_valid must be {(n, t)} and category {(n,)}, got "
                         f"{valid.shape}, {category.shape}")
    try:
        mask = np.asarray(_field(window, "agent_mask"), dtype=bool)
    except (KeyError, AttributeError):
        mask = np.ones(n, bool)
    return dict(history=history, history_valid=valid, category=category, agent_mask=mask)


def as_plans(plans, future_steps: int = N_FUTURE) -> np.ndarray:
    """(K, F, 2) float64 from an array (K, F, 2), a single plan (F, 2) or a sequence of plans."""
    p = np.asarray(plans, dtype=float)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[1:] != (future_steps, 2) or p.shape[0] < 1:
        raise ValueError(f"plans must be (K, {future_steps}, 2), got {p.shape}")
    return p


def collate(windows: Sequence, with_targets: bool = True) -> dict[str, np.ndarray]:
    """Pad windows to the largest N: history (B, N, T, 2), history_valid (B, N, T),
    category (B, N), agent_mask (B, N), ego_plan (B, F, 2) and, with ``with_targets``, future
    (B, N, F, 2), future_valid (B, N, F). Padding is zeros / False (category 0)."""
    items = [window_arrays(w) for w in windows]
    if not items:
        raise ValueError("no windows to collate")
    b, n = len(items), max(it["history"].shape[0] for it in items)
    t = items[0]["history"].shape[1]
    plan0 = np.asarray(_field(windows[0], "ego_plan"), float)
    f = plan0.shape[0]
    out = dict(history=np.zeros((b, n, t, 2)), history_valid=np.zeros((b, n, t), bool),
               category=np.zeros((b, n), np.int64), agent_mask=np.zeros((b, n), bool),
               ego_plan=np.zeros((b, f, 2)))
    if with_targets:
        out.update(future=np.zeros((b, n, f, 2)), future_valid=np.zeros((b, n, f), bool))
    for i, (w, it) in enumerate(zip(windows, items)):
        k = it["history"].shape[0]
        for name in ("history", "history_valid", "category", "agent_mask"):
            out[name][i, :k] = it[name]
        out["ego_plan"][i] = np.asarray(_field(w, "ego_plan"), float)
        if with_targets:
            out["future"][i, :k] = np.asarray(_field(w, "future"), float)
            out["future_valid"][i, :k] = np.asarray(_field(w, "future_valid"), bool)
    return out


def to_torch(batch: Mapping[str, np.ndarray], device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """Numpy batch -> tensors: float32 for coordinates, bool for masks, int64 for categories."""
    out = {}
    for name, a in batch.items():
        a = np.asarray(a)
        if a.dtype == bool:
            out[name] = torch.as_tensor(a, device=device)
        elif name == "category":
            out[name] = torch.as_tensor(a.astype(np.int64), device=device)
        else:
            out[name] = torch.as_tensor(a, dtype=torch.float32, device=device)
    return out


def plan_kind_kwargs(model, kind) -> dict:
    """``{"plan_kind": kind}`` for a model that reads the plan's kind (`ModelConfig.use_plan_kind`),
    else ``{}``: the keyword to add to its forward call. ``kind`` (B,): 1 counterfactual plan, 0
    the ego's recorded future (`WINDOW_KINDS` indices); None leaves the model's default (1)."""
    if kind is None or not getattr(getattr(model, "config", None), "use_plan_kind", False):
        return {}
    return {"plan_kind": torch.as_tensor(np.asarray(kind), dtype=torch.float32)}


def _finite(futures: np.ndarray) -> np.ndarray:
    """``futures``, or FloatingPointError if any is not finite: a forecast of NaN would score
    like no neighbour at all, and the closed loop would choose as if nobody were there."""
    if not np.isfinite(futures).all():
        raise FloatingPointError("the predictor returned positions that are not finite")
    return futures


class TorchPredictor:
    """A `Predictor` around a torch model with EPG-MGCN's forward signature
    ``model(history, history_valid, category, agent_mask, plans (B, K, F, 2)) -> (B, K, N, F, 2)``
    (`EPGMGCN`, `VLSTM`). Runs in eval mode under ``torch.inference_mode()`` (no autograd
    bookkeeping at all: x0.90 of ``no_grad``'s time for the default's call,
    experiments/speed/inference_mode_ab.py); all K plans of a window go through the model in one
    call. Every plan given to `predict` is a candidate, so a model
    that reads the plan's kind reads "counterfactual" (`ModelConfig.use_plan_kind`)."""

    def __init__(self, model: torch.nn.Module, device: str | torch.device = "cpu"):
        self.model = model.to(device).eval()
        self.device = torch.device(device)
        self.future_steps = int(model.config.future_steps)

    def predict(self, window, plans) -> np.ndarray:
        arrays = window_arrays(window)
        plans = as_plans(plans, self.future_steps)
        t = to_torch({k: v[None] for k, v in arrays.items()}, self.device)
        p = torch.as_tensor(plans[None], dtype=torch.float32, device=self.device)
        with torch.inference_mode():
            out = self.model(t["history"], t["history_valid"], t["category"], t["agent_mask"], p)
        return _finite(out[0].cpu().numpy().astype(np.float64))

    def predict_batch(self, batch: Mapping[str, np.ndarray], plans: np.ndarray,
                      plan_kind: np.ndarray | None = None) -> np.ndarray:
        """Padded batch (`collate`) and plans (B, K, F, 2) -> (B, K, N, F, 2) float64.
        ``plan_kind`` (B,): 1 counterfactual, 0 each window's recorded ego future (None: 1)."""
        t = to_torch({k: batch[k] for k in ("history", "history_valid", "category", "agent_mask")},
                     self.device)
        p = torch.as_tensor(np.asarray(plans, float), dtype=torch.float32, device=self.device)
        with torch.inference_mode():
            out = self.model(t["history"], t["history_valid"], t["category"], t["agent_mask"], p,
                             **plan_kind_kwargs(self.model, plan_kind))
        return _finite(out.cpu().numpy().astype(np.float64))


class ConstantVelocityPredictor:
    """The paper's CV baseline as a `Predictor` (`constant_velocity_kalman`); the same
    prediction for every plan, row 0 = the plan."""

    def __init__(self, future_steps: int = N_FUTURE, dt_s: float = STEP_S,
                 accel_noise_mps2: float = CV_ACCEL_NOISE_MPS2, pos_noise_m: float = CV_POS_NOISE_M):
        self.future_steps, self.dt_s = future_steps, dt_s
        self.accel_noise_mps2, self.pos_noise_m = accel_noise_mps2, pos_noise_m

    def predict(self, window, plans) -> np.ndarray:
        arrays = window_arrays(window)
        plans = as_plans(plans, self.future_steps)
        valid = arrays["history_valid"] & arrays["agent_mask"][:, None]
        cv = constant_velocity_kalman(arrays["history"], valid, self.future_steps, self.dt_s,
                                      self.accel_noise_mps2, self.pos_noise_m)
        cv = np.where(arrays["agent_mask"][:, None, None], cv, 0.0)
        out = np.repeat(cv[None], plans.shape[0], axis=0)
        out[:, 0] = plans
        return out


# -- loss and metrics --------------------------------------------------------------------------

def _point_mask(future_valid, agent_mask, exclude_ego: bool, xp):
    m = future_valid.astype(bool) if xp is np else future_valid.bool()
    if agent_mask is not None:
        am = agent_mask.astype(bool) if xp is np else agent_mask.bool()
        m = m & am[..., None]
    if exclude_ego:
        keep = xp.ones(m.shape[-2], dtype=bool) if xp is np else torch.ones(
            m.shape[-2], dtype=torch.bool, device=m.device)
        keep[0] = False
        m = m & keep[:, None]
    return m


def displacement_loss(pred: torch.Tensor, future: torch.Tensor, future_valid: torch.Tensor,
                      agent_mask: torch.Tensor | None = None, exclude_ego: bool = True,
                      eps: float = 1e-6, agent_weight: torch.Tensor | None = None) -> torch.Tensor:
    """Masked mean Euclidean displacement (the ADE, differentiable) -- the training loss.

    Shapes: pred, future (..., N, F, 2), future_valid (..., N, F), agent_mask (..., N).
    Why this loss: the paper's model is deterministic and is judged by ADE/FDE, so the loss is
    the ADE itself; a Gaussian NLL would need variance outputs the paper does not have. The
    distance (not its square) keeps the few large long-horizon / noisy-label errors from
    dominating the gradient. ``eps`` inside the square root keeps the gradient finite at zero
    error. The ego (row 0, its row is the plan) is excluded by default. 0 if nothing is valid.
    ``agent_weight`` (..., N): a weight per agent (a weighted mean over the valid points).
    """
    m = _point_mask(future_valid, agent_mask, exclude_ego, torch)
    d = torch.sqrt(((pred - future) ** 2).sum(-1) + eps)
    w = m.to(d.dtype)
    if agent_weight is not None:
        w = w * agent_weight[..., None].to(d.dtype)
    return (d * w).sum() / w.sum().clamp_min(1.0)


def plan_effect_loss(pred: torch.Tensor, future: torch.Tensor, future_valid: torch.Tensor,
                     agent_mask: torch.Tensor, ref: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Masked mean plan-effect error [m]: for each window i of a batch of decision groups
    (`epgsim.data.dataset.collate_groups`; the windows of a group share their agents, in one
    order, and their history), the predicted displacement of every neighbour from its own
    group reference's prediction, ``pred[i] - pred[ref[i]]``, against the true one,
    ``future[i] - future[ref[i]]``; the norm of the difference, averaged over the points valid
    in both windows (ego row 0 and the references themselves excluded). 0 if nothing is valid.

    Shapes: pred, future (B, N, F, 2), future_valid (B, N, F), agent_mask (B, N), ref (B,) long.
    Why: the ADE loss asks for each future on its own; the error common to a group's windows
    (what the history leaves open) dominates it, and the plan effect, the part that differs
    between plans, is a small share of it. This loss is the plan-effect error of the closed
    loop (`epgsim.closedloop.report.counterfactual_errors`) made differentiable, with any group member,
    not only `keep`, as the reference.
    """
    m = _point_mask(future_valid, agent_mask, True, torch) & _point_mask(future_valid[ref], agent_mask[ref], True, torch)
    m = m & (ref != torch.arange(ref.shape[0], device=ref.device))[:, None, None]  # not the references
    d = (pred - pred[ref]) - (future - future[ref])
    err = torch.sqrt((d ** 2).sum(-1) + eps)
    w = m.to(err.dtype)
    return (err * w).sum() / w.sum().clamp_min(1.0)


def masked_ade(pred: np.ndarray, future: np.ndarray, future_valid: np.ndarray,
               agent_mask: np.ndarray | None = None, exclude_ego: bool = True) -> float:
    """Mean displacement [m] over every valid (agent, step); nan if none. Shapes as
    `displacement_loss` (numpy)."""
    m = _point_mask(np.asarray(future_valid), None if agent_mask is None else np.asarray(agent_mask),
                    exclude_ego, np)
    d = np.linalg.norm(np.asarray(pred, float) - np.asarray(future, float), axis=-1)
    m = np.broadcast_to(m, d.shape)
    return float(d[m].mean()) if m.any() else float("nan")


def masked_fde(pred: np.ndarray, future: np.ndarray, future_valid: np.ndarray,
               agent_mask: np.ndarray | None = None, exclude_ego: bool = True,
               step: int = -1) -> float:
    """Mean displacement [m] at future step ``step`` (default the last, 5 s) over the agents
    valid there; nan if none (FDE@1s is ``step=4``)."""
    m = _point_mask(np.asarray(future_valid), None if agent_mask is None else np.asarray(agent_mask),
                    exclude_ego, np)
    d = np.linalg.norm(np.asarray(pred, float) - np.asarray(future, float), axis=-1)
    m = np.broadcast_to(m, d.shape)[..., step]
    d = d[..., step]
    return float(d[m].mean()) if m.any() else float("nan")
