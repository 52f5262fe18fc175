"""Prediction windows cut from `Tracks`: the NGSIM protocol of the paper.

At 5 Hz (`STEP_S`): 3 s of history = 16 points including the current one, 5 s of future = 25
points; the targets are the vehicles within +/-90 ft (27.43 m) longitudinally of the ego in its
lane or the adjacent lanes. Agent 0 of a window is the ego, the vehicle whose plan is given.

Local frame: origin at the ego's centre at the current (last history) frame; by default the
x axis is the ROAD direction (world +x, ``frame_heading="road"``), which is what NGSIM studies
use (their coordinates are Local_X/Local_Y along the road): lanes stay horizontal, a lateral
offset means a lane offset, and the frame does not wobble with the ego's steering noise. With
``frame_heading="ego"`` the x axis is the ego's heading at the current frame instead. Either
way the transform is kept in the window (``origin``, ``heading_rad``) and `to_local` /
`to_world` are exact inverses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from epgsim.core import N_FUTURE, N_HISTORY, NEIGHBOUR_LONGITUDINAL_M, STEP_S
from epgsim.data.tracks import Tracks

WINDOW_KINDS = ("natural", "planned")

_BOUNDARY_TOL_M = 1e-9  # the longitudinal boundary is inclusive up to float rounding


def _rotation(heading: float) -> np.ndarray:
    c, s = np.cos(heading), np.sin(heading)
    return np.array([[c, -s], [s, c]])


def to_local(xy_world: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """World (..., 2) -> local frame with ``origin`` (2,) and x axis at ``heading`` [rad]:
    ``R(-heading) @ (xy - origin)``."""
    d = np.asarray(xy_world, float) - np.asarray(origin, float)
    return d @ _rotation(heading)  # row vectors: d @ R == (R^T d^T)^T


def to_world(xy_local: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """Inverse of `to_local`: ``R(heading) @ xy + origin``."""
    return np.asarray(xy_local, float) @ _rotation(heading).T + np.asarray(origin, float)


@dataclass(frozen=True, eq=False)  # arrays inside: compare fields explicitly
class Window:
    """One prediction sample; N agents, agent 0 = the ego.

    Shapes (local frame, metres; masked entries hold zeros):
        history (N, 16, 2), history_valid (N, 16) bool -- index 15 is the current frame
        future (N, 25, 2), future_valid (N, 25) bool -- the 25 frames after it
        category (N,) int8 (`Category`); ids (N,) int64; size (N, 2) [m] length, width
        lane (N,) int16 -- at the current frame
        ego_plan (25, 2) -- the ego's future (its true future in the tracks, = future[0])
        origin (2,) -- world xy of the ego's centre at the current frame
        heading_rad -- x axis of the local frame in the world (0 = along the road)
        t_s -- time of the current frame [s]; frame -- its index in the tracks
        kind -- "natural" (recorded traffic) or "planned" (the ego drove a given plan)
        scene_id, source -- free labels (episode / file name, "ngsim", "sumo", ...)
    """

    history: np.ndarray
    history_valid: np.ndarray
    future: np.ndarray
    future_valid: np.ndarray
    category: np.ndarray
    ids: np.ndarray
    size: np.ndarray
    lane: np.ndarray
    ego_plan: np.ndarray
    origin: np.ndarray
    heading_rad: float
    t_s: float
    kind: str = "natural"
    frame: int = -1
    scene_id: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        n = self.ids.shape[0]
        if n < 1:
            raise ValueError("a window has at least the ego")
        if self.history.shape != (n, N_HISTORY, 2) or self.future.shape != (n, N_FUTURE, 2):
            raise ValueError(f"bad shapes {self.history.shape}, {self.future.shape} for {n} agents")
        if self.ego_plan.shape != (N_FUTURE, 2):
            raise ValueError(f"ego_plan must be ({N_FUTURE}, 2), got {self.ego_plan.shape}")
        if self.kind not in WINDOW_KINDS:
            raise ValueError(f"kind must be one of {WINDOW_KINDS}, got {self.kind!r}")

    @property
    def n_agents(self) -> int:
        return int(self.ids.shape[0])

    @property
    def ego_id(self) -> int:
        return int(self.ids[0])


def neighbours(tracks: Tracks, frame: int, ego_col: int,
               longitudinal_m: float = NEIGHBOUR_LONGITUDINAL_M, adjacent_lanes: int = 1) -> np.ndarray:
    """Columns of the ego's neighbours at ``frame``, ego excluded.

    A vehicle is in when it is valid at ``frame``, ``|x - x_ego| <= longitudinal_m`` (centre to
    centre, boundary included) and ``|lane - lane_ego| <= adjacent_lanes`` by lane index at that
    frame. Vehicles with lane -1 are never neighbours, and an ego with lane -1 has none.
    Sorted by Euclidean centre distance (rounded to 1e-6 m), then by id.
    """
    valid = tracks.valid[frame]
    lane = tracks.lane[frame].astype(np.int64)
    ego_lane = int(lane[ego_col])
    if ego_lane < 0:
        return np.zeros(0, np.int64)
    d = tracks.xy[frame] - tracks.xy[frame, ego_col]
    inside = (
        valid
        & (lane >= 0)
        & (np.abs(lane - ego_lane) <= adjacent_lanes)
        & (np.abs(d[:, 0]) <= longitudinal_m + _BOUNDARY_TOL_M)
    )
    inside[ego_col] = False
    cols = np.flatnonzero(inside)
    dist = np.round(np.hypot(d[cols, 0], d[cols, 1]), 6)
    return cols[np.lexsort((tracks.ids[cols], dist))].astype(np.int64)


def cut_windows(tracks: Tracks, ego_ids=None, stride: int = 1, kind: str = "natural",
                longitudinal_m: float = NEIGHBOUR_LONGITUDINAL_M, adjacent_lanes: int = 1,
                require_full_future_for_targets: bool = False, frame_heading: str = "road",
                scene_id: str = "", source: str = "") -> list[Window]:
    """Every window of ``tracks``: current frames ``t = 15, 15 + stride, ...`` up to ``T - 26``
    at which the ego is valid at all 41 frames ``t - 15 .. t + 25``.

    Egos: every vehicle (``ego_ids=None``; ``tracks.ego_id`` is not special) or only the given
    ids (ids absent from the tracks give no windows). Targets: `neighbours` at frame ``t``,
    each with its history and future where valid (masks False, zeros elsewhere, e.g. a vehicle
    that appears mid-history or leaves mid-future); ``require_full_future_for_targets`` drops
    targets not valid at all 25 future frames. Order: by ego id, then by time.
    The tracks must be at 5 Hz (``dt_s == STEP_S``).
    """
    if kind not in WINDOW_KINDS:
        raise ValueError(f"kind must be one of {WINDOW_KINDS}, got {kind!r}")
    if frame_heading not in ("road", "ego"):
        raise ValueError(f"frame_heading must be 'road' or 'ego', got {frame_heading!r}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if abs(tracks.dt_s - STEP_S) > 1e-9:
        raise ValueError(f"windows are cut at {STEP_S} s, tracks have dt_s={tracks.dt_s}: resample")
    T = tracks.n_frames
    h, f = N_HISTORY - 1, N_FUTURE
    span = h + 1 + f
    if ego_ids is None:
        ego_cols = np.arange(tracks.n_vehicles)
    else:
        wanted = np.unique(np.asarray(list(ego_ids), np.int64))
        ego_cols = np.flatnonzero(np.isin(tracks.ids, wanted))
    frames = np.arange(h, T - f, stride)
    out: list[Window] = []
    if frames.size == 0:
        return out
    # full[t, v]: v valid at every frame t-15 .. t+25 (cumulative count over the span)
    csum = np.concatenate([np.zeros((1, tracks.n_vehicles), np.int64),
                           np.cumsum(tracks.valid, axis=0, dtype=np.int64)])
    for ego in ego_cols:
        full = (csum[frames + f + 1, ego] - csum[frames - h, ego]) == span
        for t in frames[full]:
            out.append(_window(tracks, int(t), int(ego), kind, longitudinal_m, adjacent_lanes,
                               require_full_future_for_targets, frame_heading, scene_id, source))
    return out


def _window(tracks: Tracks, t: int, ego: int, kind: str, longitudinal_m: float,
            adjacent_lanes: int, full_future: bool, frame_heading: str, scene_id: str,
            source: str) -> Window:
    h = N_HISTORY - 1
    targets = neighbours(tracks, t, ego, longitudinal_m, adjacent_lanes)
    if full_future and targets.size:
        targets = targets[tracks.valid[t + 1:t + 1 + N_FUTURE, targets].all(axis=0)]
    cols = np.concatenate([[ego], targets]).astype(np.int64)
    origin = tracks.xy[t, ego].copy()
    heading = float(tracks.heading[t, ego]) if frame_heading == "ego" else 0.0

    def part(lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        mask = tracks.valid[lo:hi, cols].T  # (N, L)
        xy = to_local(np.swapaxes(tracks.xy[lo:hi, cols], 0, 1), origin, heading)
        xy[~mask] = 0.0
        return xy, mask.copy()

    history, history_valid = part(t - h, t + 1)
    future, future_valid = part(t + 1, t + 1 + N_FUTURE)
    return Window(
        history=history, history_valid=history_valid, future=future, future_valid=future_valid,
        category=tracks.category[cols].astype(np.int8), ids=tracks.ids[cols].astype(np.int64),
        size=tracks.size[cols].astype(float), lane=tracks.lane[t, cols].astype(np.int16),
        ego_plan=future[0].copy(), origin=origin, heading_rad=heading, t_s=float(tracks.t[t]),
        kind=kind, frame=t, scene_id=scene_id, source=source,
    )


def stack_windows(windows: list[Window], n_max: int | None = None) -> dict[str, np.ndarray]:
    """Pad windows to ``Nmax`` agents (the largest N, or ``n_max``) and stack them (B windows).

    Keys and shapes:
        history (B, Nmax, 16, 2) float32; history_valid (B, Nmax, 16) bool
        future (B, Nmax, 25, 2) float32; future_valid (B, Nmax, 25) bool
        category (B, Nmax) int8 (padding 0); agent_mask (B, Nmax) bool (True = a real agent)
        ids (B, Nmax) int64 (padding -1); lane (B, Nmax) int16 (padding -1)
        size (B, Nmax, 2) float32; ego_plan (B, 25, 2) float32
        origin (B, 2) float64; heading (B,) float64; t (B,) float64
    Padded entries are zeros with False masks (except the -1 paddings above).
    """
    B = len(windows)
    n_needed = max((w.n_agents for w in windows), default=0)
    if n_max is None:
        n_max = n_needed
    elif n_needed > n_max:
        raise ValueError(f"a window has {n_needed} agents, more than n_max={n_max}")
    out = {
        "history": np.zeros((B, n_max, N_HISTORY, 2), np.float32),
        "history_valid": np.zeros((B, n_max, N_HISTORY), bool),
        "future": np.zeros((B, n_max, N_FUTURE, 2), np.float32),
        "future_valid": np.zeros((B, n_max, N_FUTURE), bool),
        "category": np.zeros((B, n_max), np.int8),
        "agent_mask": np.zeros((B, n_max), bool),
        "ids": np.full((B, n_max), -1, np.int64),
        "lane": np.full((B, n_max), -1, np.int16),
        "size": np.zeros((B, n_max, 2), np.float32),
        "ego_plan": np.zeros((B, N_FUTURE, 2), np.float32),
        "origin": np.zeros((B, 2)),
        "heading": np.zeros(B),
        "t": np.zeros(B),
    }
    for b, w in enumerate(windows):
        n = w.n_agents
        out["history"][b, :n] = w.history
        out["history_valid"][b, :n] = w.history_valid
        out["future"][b, :n] = w.future
        out["future_valid"][b, :n] = w.future_valid
        out["category"][b, :n] = w.category
        out["agent_mask"][b, :n] = True
        out["ids"][b, :n] = w.ids
        out["lane"][b, :n] = w.lane
        out["size"][b, :n] = w.size
        out["ego_plan"][b] = w.ego_plan
        out["origin"][b] = w.origin
        out["heading"][b] = w.heading_rad
        out["t"][b] = w.t_s
    return out


def target_points(windows: list[Window]) -> int:
    """The (neighbour, future step) points that training losses and prediction metrics are
    taken over (the ego, agent 0, is the plan, not a target)."""
    return sum(int(w.future_valid[1:].sum()) for w in windows)
