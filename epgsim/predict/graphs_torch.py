"""Torch mirror of `epgsim.predict.graphs` (same definitions, shapes and conventions; read that
module's docstring), used inside the network so that the graphs are built on the model's device
without a numpy round trip. Tests check it against the numpy reference."""

from __future__ import annotations

import math

import torch

from epgsim.core import STEP_S
from epgsim.predict.graphs import (
    DISTANCE_THRESHOLD_M,
    MIN_DISTANCE_M,
    PLAN_BETA_DEG,
    STOP_SPEED_MPS,
)


def moving_direction(history: torch.Tensor, valid: torch.Tensor, dt_s: float = STEP_S,
                     stop_speed_mps: float = STOP_SPEED_MPS) -> torch.Tensor:
    """(..., N, T, 2) unit moving directions."""
    step = history[..., 1:, :] - history[..., :-1, :]
    step_ok = valid[..., 1:] & valid[..., :-1]
    zeros = torch.zeros_like(history[..., :1, :])
    no = torch.zeros_like(valid[..., :1])
    fwd = torch.cat([step, zeros], dim=-2)
    fwd_ok = torch.cat([step_ok, no], dim=-1)
    bwd = torch.cat([zeros, step], dim=-2)
    bwd_ok = torch.cat([no, step_ok], dim=-1)
    d = torch.where(fwd_ok[..., None], fwd, bwd)
    ok = fwd_ok | bwd_ok
    length = torch.hypot(d[..., 0], d[..., 1])
    moving = ok & (length >= stop_speed_mps * dt_s)
    unit = d / torch.where(moving, length, torch.ones_like(length))[..., None]
    fallback = torch.zeros_like(unit)
    fallback[..., 0] = 1.0
    return torch.where(moving[..., None], unit, fallback)


def _per_step(history: torch.Tensor, valid: torch.Tensor):
    pt = history.transpose(-3, -2)
    vt = valid.transpose(-2, -1)
    pt = torch.where(vt[..., None], pt, torch.zeros_like(pt))
    dij = pt[..., None, :, :] - pt[..., :, None, :]
    dist = torch.hypot(dij[..., 0], dij[..., 1])
    n = pt.shape[-2]
    eye = torch.eye(n, dtype=torch.bool, device=history.device)
    pair = vt[..., :, None] & vt[..., None, :] & ~eye
    return pt, vt, dij, dist, pair


def distance_graph(history: torch.Tensor, valid: torch.Tensor,
                   threshold_m: float = DISTANCE_THRESHOLD_M) -> torch.Tensor:
    _, _, _, dist, pair = _per_step(history, valid)
    near = pair & (dist <= threshold_m)
    return torch.where(near, 1.0 / dist.clamp_min(MIN_DISTANCE_M), torch.zeros_like(dist))


def visibility_graph(history: torch.Tensor, valid: torch.Tensor,
                     directions: torch.Tensor) -> torch.Tensor:
    _, _, dij, dist, pair = _per_step(history, valid)
    di = directions.transpose(-3, -2)[..., :, None, :]
    dot = (di * dij).sum(-1)
    seen = pair & (dot > 0.0)
    return torch.where(seen, dot / dist.clamp_min(MIN_DISTANCE_M) ** 2, torch.zeros_like(dot))


def planning_graph(history: torch.Tensor, valid: torch.Tensor, ego_plan: torch.Tensor,
                   directions: torch.Tensor, beta_deg: float = PLAN_BETA_DEG) -> torch.Tensor:
    """Leading dimensions of ``ego_plan`` (..., F, 2) broadcast against ``history``'s, e.g.
    history (B, 1, N, T, 2) with plans (B, K, F, 2) gives (B, K, T, N, N)."""
    pt = history.transpose(-3, -2)
    vt = valid.transpose(-2, -1)
    target = ego_plan[..., -1, :][..., None, None, :]
    dp = target - torch.where(vt[..., None], pt, torch.zeros_like(pt))
    length = torch.hypot(dp[..., 0], dp[..., 1])
    di = directions.transpose(-3, -2)
    cos = (di * dp).sum(-1) / length.clamp_min(1e-9)
    n = pt.shape[-2]
    not_ego = torch.arange(n, device=history.device) != 0
    link = vt & vt[..., :1] & not_ego & (length > 1e-9) & (cos >= math.cos(math.radians(beta_deg)))
    out = torch.zeros(link.shape + (n,), dtype=history.dtype, device=history.device)
    out[..., 0] = link.to(history.dtype)
    return out


def category_graph(category: torch.Tensor, valid: torch.Tensor,
                   dtype: torch.dtype = torch.float32) -> torch.Tensor:
    vt = valid.transpose(-2, -1)
    n = category.shape[-1]
    same = (category[..., :, None] == category[..., None, :])[..., None, :, :]
    eye = torch.eye(n, dtype=torch.bool, device=category.device)
    pair = vt[..., :, None] & vt[..., None, :] & ~eye
    return (same & pair).to(dtype)


def normalize_adjacency(adjacency: torch.Tensor) -> torch.Tensor:
    """``norm(E + I)`` with COLUMN sums (the paper's ``sum_i``)."""
    n = adjacency.shape[-1]
    e = adjacency + torch.eye(n, dtype=adjacency.dtype, device=adjacency.device)
    return e / e.sum(dim=-2, keepdim=True)


def hop_operator(adjacency: torch.Tensor, n_hops: int) -> torch.Tensor:
    """(..., T, N, n_hops * N): ``[A, A^2, ...]`` side by side, A = `normalize_adjacency`, so
    that ``P @ Y`` with Y (..., T, n_hops * N, C) (hop k's features in rows k*N..k*N+N-1)
    sums the hops in one matmul."""
    # contiguous: the graphs come out of elementwise ops on transposed (N, T) inputs, which keep
    # a permuted memory layout (T innermost), and a matmul on that layout copies every step's
    # matrix before multiplying (about 20x slower at N = 30)
    a = normalize_adjacency(adjacency).contiguous()
    hops = [a]
    for _ in range(n_hops - 1):
        hops.append(hops[-1] @ a)
    return torch.cat(hops, dim=-1)
