"""The four interaction graphs of EPG-MGCN (paper Sec. IV-A, Eqs. 4-9), in pure numpy.

This module is the reference implementation; `epgsim.predict.graphs_torch` mirrors it for use
inside the network (tests check that both agree). No torch here.

Conventions
-----------
Shapes (any number of leading batch dimensions ``...``; N agents, T observed steps, node 0 =
the ego):
    history (..., N, T, 2) [m] local frame; valid (..., N, T) bool; category (..., N) int;
    ego_plan (..., F, 2) [m]; every adjacency is (..., T, N, N), one matrix per observed step.

Edge direction: ``E[..., t, i, j] = e_ij`` is the weight with which agent j influences agent i
at step t; a graph convolution computes ``Z'_i = sum_j norm(E + I)_ij Z_j``. So:

- distance (Eq. 4): symmetric, ``1 / ||p_i - p_j||`` when that distance is <= d_D (10 m,
  inclusive; distances below 0.1 m are clamped to 0.1 m so that coincident agents stay finite);
- visibility (Eqs. 5-6): directed, ``e_ij = cos(alpha_ij) / ||p_i - p_j||`` when agent j lies in
  the 180-degree field of view of agent i, i.e. strictly ahead of i along its moving direction
  (``d_i . d_ij > 0``). An agent behind sees (is influenced by) the one ahead, not vice versa.
  The paper gives no range limit, so none is applied;
- planning (Eqs. 7-8): directed, the only nonzero entries are ``e_i0`` (column 0): 1 when
  the ego's PLANNED FINAL position lies within +/- beta (20 degrees, inclusive) of agent i's
  moving direction (``cos alpha^P_i0 >= cos beta``), i.e. the ego node 0 influences the agents
  heading towards where the ego will be. The final plan point is used at every observed step t
  (the paper's ``p_0^{t+T_pred}`` is only known for the current step). The ego itself (i = 0)
  and an agent exactly on the final point get no edge;
- category (Eq. 9): symmetric, 1 between distinct agents of the same category.

Every graph has a zero diagonal: self-influence enters only through the identity of
``E^ = E + I`` (Eq. 9 would otherwise give ``e_ii = 1`` and the distance graph ``1/0``).

A node is present at step t when ``valid[..., i, t]`` (and, for batches, its agent mask) holds;
an absent node (padding, not yet observed, gone) has no edges at all at that step, in either
direction, so it cannot change the features of the present ones.

Moving direction (the paper defines ``d_i = p_i^{t+1} - p_i^t`` and is silent at the last
observed step, where ``p^{t+1}`` is in the future): we use the paper's forward displacement
wherever both points are observed, else the backward displacement ``p^t - p^{t-1}`` (always the
case at the current, last step). When neither is available, or the chosen displacement is
shorter than ``stop_speed_mps * dt_s`` (a stopped vehicle: the direction of a tiny displacement
is noise), the direction falls back to +x, the local frame's forward axis (road / ego heading).

Normalisation (Sec. IV-B): ``e^_ij = e_ij / sum_i e_ij`` -- the paper sums over the FIRST index
i, so every COLUMN of ``norm(E + I)`` sums to 1 (the influence sent out by agent j is split
among its receivers, itself included); rows need not sum to 1. Because ``E + I`` has a 1 on the
diagonal no column sum is ever 0. Hops (the paper uses 2): hop k uses the k-th power of the
normalised matrix, ``A^k``; powers of a column-stochastic matrix stay column-stochastic.
"""

from __future__ import annotations

import numpy as np

from epgsim.core import STEP_S

DISTANCE_THRESHOLD_M = 10.0
PLAN_BETA_DEG = 20.0
STOP_SPEED_MPS = 0.1
MIN_DISTANCE_M = 0.1
GRAPH_NAMES = ("distance", "visibility", "planning", "category")


def node_valid(history_valid: np.ndarray, agent_mask: np.ndarray | None = None) -> np.ndarray:
    """(..., N, T) bool: present at each step (history_valid and, if given, agent_mask (..., N))."""
    v = np.asarray(history_valid, bool)
    if agent_mask is not None:
        v = v & np.asarray(agent_mask, bool)[..., None]
    return v


def moving_direction(history: np.ndarray, valid: np.ndarray, dt_s: float = STEP_S,
                     stop_speed_mps: float = STOP_SPEED_MPS) -> np.ndarray:
    """(..., N, T, 2) unit moving directions (module docstring: forward displacement, else
    backward, else / when stopped +x)."""
    p = np.asarray(history, float)
    v = np.asarray(valid, bool)
    step = p[..., 1:, :] - p[..., :-1, :]  # step[t] = p[t+1] - p[t]
    step_ok = v[..., 1:] & v[..., :-1]
    zeros = np.zeros_like(p[..., :1, :])
    no = np.zeros_like(v[..., :1])
    fwd = np.concatenate([step, zeros], axis=-2)
    fwd_ok = np.concatenate([step_ok, no], axis=-1)
    bwd = np.concatenate([zeros, step], axis=-2)
    bwd_ok = np.concatenate([no, step_ok], axis=-1)
    d = np.where(fwd_ok[..., None], fwd, bwd)
    ok = fwd_ok | bwd_ok
    length = np.linalg.norm(d, axis=-1)
    moving = ok & (length >= stop_speed_mps * dt_s)
    unit = d / np.where(moving, length, 1.0)[..., None]
    fallback = np.broadcast_to(np.array([1.0, 0.0]), unit.shape)
    return np.where(moving[..., None], unit, fallback)


def _per_step(history: np.ndarray, valid: np.ndarray):
    """Positions (..., T, N, 2), presence (..., T, N) and the pair quantities at each step:
    ``d_ij = p_j - p_i`` (..., T, N, N, 2), its length, and the pair mask (both present, i != j)."""
    pt = np.swapaxes(np.asarray(history, float), -3, -2)
    vt = np.swapaxes(np.asarray(valid, bool), -2, -1)
    pt = np.where(vt[..., None], pt, 0.0)  # absent nodes may hold garbage
    dij = pt[..., None, :, :] - pt[..., :, None, :]
    dist = np.linalg.norm(dij, axis=-1)
    n = pt.shape[-2]
    pair = vt[..., :, None] & vt[..., None, :] & ~np.eye(n, dtype=bool)
    return pt, vt, dij, dist, pair


def distance_graph(history: np.ndarray, valid: np.ndarray,
                   threshold_m: float = DISTANCE_THRESHOLD_M) -> np.ndarray:
    """Eq. 4: (..., T, N, N), ``1/||p_i - p_j||`` within ``threshold_m`` (inclusive)."""
    _, _, _, dist, pair = _per_step(history, valid)
    near = pair & (dist <= threshold_m)
    return np.where(near, 1.0 / np.maximum(dist, MIN_DISTANCE_M), 0.0)


def visibility_graph(history: np.ndarray, valid: np.ndarray,
                     directions: np.ndarray | None = None, dt_s: float = STEP_S,
                     stop_speed_mps: float = STOP_SPEED_MPS) -> np.ndarray:
    """Eqs. 5-6: (..., T, N, N), ``e_ij = cos(alpha_ij) / ||d_ij||`` if j is ahead of i.

    ``directions`` (..., N, T, 2) unit vectors, default `moving_direction`."""
    if directions is None:
        directions = moving_direction(history, valid, dt_s, stop_speed_mps)
    _, _, dij, dist, pair = _per_step(history, valid)
    di = np.swapaxes(np.asarray(directions, float), -3, -2)[..., :, None, :]  # (..., T, N, 1, 2)
    dot = np.sum(di * dij, axis=-1)  # |d_i| = 1, so cos(alpha)/dist = dot / dist^2
    seen = pair & (dot > 0.0)
    return np.where(seen, dot / np.maximum(dist, MIN_DISTANCE_M) ** 2, 0.0)


def planning_graph(history: np.ndarray, valid: np.ndarray, ego_plan: np.ndarray,
                   beta_deg: float = PLAN_BETA_DEG, directions: np.ndarray | None = None,
                   dt_s: float = STEP_S, stop_speed_mps: float = STOP_SPEED_MPS) -> np.ndarray:
    """Eqs. 7-8: (..., T, N, N) with nonzero entries only in column 0: ``E[..., t, i, 0] = 1``
    when agent i (i >= 1) moves within +/- ``beta_deg`` of the ego's planned final position.

    ``ego_plan`` (..., F, 2); leading dimensions broadcast against those of ``history``."""
    if directions is None:
        directions = moving_direction(history, valid, dt_s, stop_speed_mps)
    pt = np.swapaxes(np.asarray(history, float), -3, -2)
    vt = np.swapaxes(np.asarray(valid, bool), -2, -1)
    target = np.asarray(ego_plan, float)[..., -1, :][..., None, None, :]  # (..., 1, 1, 2)
    dp = target - np.where(vt[..., None], pt, 0.0)  # (..., T, N, 2)
    length = np.linalg.norm(dp, axis=-1)
    di = np.swapaxes(np.asarray(directions, float), -3, -2)
    cos = np.sum(di * dp, axis=-1) / np.maximum(length, 1e-9)
    n = pt.shape[-2]
    not_ego = np.arange(n) != 0
    link = vt & vt[..., :1] & not_ego & (length > 1e-9) & (cos >= np.cos(np.deg2rad(beta_deg)))
    out = np.zeros(link.shape + (n,))
    out[..., 0] = link
    return out


def category_graph(category: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Eq. 9: (..., T, N, N), 1 between distinct present agents of the same category."""
    c = np.asarray(category)
    vt = np.swapaxes(np.asarray(valid, bool), -2, -1)  # (..., T, N)
    n = c.shape[-1]
    same = (c[..., :, None] == c[..., None, :])[..., None, :, :]
    pair = vt[..., :, None] & vt[..., None, :] & ~np.eye(n, dtype=bool)
    return (same & pair).astype(float)


def normalize_adjacency(adjacency: np.ndarray) -> np.ndarray:
    """``norm(E + I)``: add the identity, divide each entry by its COLUMN sum (``sum_i``)."""
    e = np.asarray(adjacency, float) + np.eye(adjacency.shape[-1])
    return e / e.sum(axis=-2, keepdims=True)


def hop_matrices(normalized: np.ndarray, n_hops: int = 2) -> np.ndarray:
    """(..., T, n_hops, N, N): ``A, A @ A, ...`` of a normalised adjacency (..., T, N, N)."""
    hops = [normalized]
    for _ in range(n_hops - 1):
        hops.append(hops[-1] @ normalized)
    return np.stack(hops, axis=-3)


def build_graphs(history: np.ndarray, history_valid: np.ndarray, category: np.ndarray,
                 ego_plan: np.ndarray, agent_mask: np.ndarray | None = None,
                 distance_threshold_m: float = DISTANCE_THRESHOLD_M,
                 beta_deg: float = PLAN_BETA_DEG, dt_s: float = STEP_S,
                 stop_speed_mps: float = STOP_SPEED_MPS) -> dict[str, np.ndarray]:
    """All four raw adjacencies {name: (..., T, N, N)} (un-normalised, zero diagonal)."""
    valid = node_valid(history_valid, agent_mask)
    dirs = moving_direction(history, valid, dt_s, stop_speed_mps)
    return {
        "distance": distance_graph(history, valid, distance_threshold_m),
        "visibility": visibility_graph(history, valid, dirs),
        "planning": planning_graph(history, valid, ego_plan, beta_deg, dirs),
        "category": category_graph(category, valid),
    }
