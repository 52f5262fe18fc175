"""What a decision's safety checks looked at beyond the predictors' window: the record its figures draw.

The predictors see only their window (+/-27.4 m, the ego's and the adjacent lanes), but the
true safety check judges every plan against every vehicle within `SAFETY_RADIUS_M` of the ego at
t0, and the predicted check against every perceived vehicle, those outside the window at
constant velocity (`epgsim.perception.OutsideWindow`). A `Decision` keeps the window's agents;
`Surroundings` keeps the others, so that a figure can show the vehicle behind a plan's low score
or its collision wherever it was. Numpy only, local frame of the decision's window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from epgsim.core import N_FUTURE, Scene
from epgsim.data.tracks import Tracks
from epgsim.data.windows import Window, to_local
from epgsim.perception import OutsideWindow


@dataclass(frozen=True, eq=False)  # arrays inside
class Surroundings:
    """The vehicles near the ego at a decision that are not agents of its window.

    Shapes (K plans, M vehicles, F = 25 future steps; the window's local frame, metres):
        ids (M,) int64; category (M,) int8 (`epgsim.core.Category`); size (M, 2) length, width
        xy0 (M, 2) centre at t0; heading_rad (M,) at t0 (world frame: 0 = along the road)
        true (K, M, F, 2), true_valid (K, M, F): each plan's branch (zeros where invalid)
        predicted (M, F, 2): what the predicted safety check assumed, constant velocity
        (NaN for a vehicle it did not perceive)
        window_heading_rad (N,): the heading of each window agent at t0 (agent 0 = the ego)
        checked_ids (C,) int64: the vehicles of the true safety check, in its order (a
        `PlanSafety.collision_with` of the true futures indexes it)
    """

    ids: np.ndarray
    category: np.ndarray
    size: np.ndarray
    xy0: np.ndarray
    heading_rad: np.ndarray
    true: np.ndarray
    true_valid: np.ndarray
    predicted: np.ndarray
    window_heading_rad: np.ndarray
    checked_ids: np.ndarray

    @property
    def n_vehicles(self) -> int:
        return int(self.ids.shape[0])


def surroundings_of(window: Window, scene0: Scene, near: Scene, perceived: Scene, tracks: list[Tracks]) -> Surroundings:
    """The `Surroundings` of a decision: ``near`` (the true check's vehicles at t0, world
    frame), ``perceived`` (the predicted check's traffic), ``tracks`` (each plan's branch)."""
    out = ~np.isin(near.ids, window.ids)
    ids = near.ids[out].astype(np.int64)
    K, M = len(tracks), int(out.sum())
    true = np.zeros((K, M, N_FUTURE, 2))
    true_valid = np.zeros((K, M, N_FUTURE), bool)
    for k, tk in enumerate(tracks):
        col = {int(v): i for i, v in enumerate(tk.ids)}
        for m, vid in enumerate(ids):
            c = col.get(int(vid))
            if c is not None:
                true_valid[k, m] = tk.valid[:, c]
                true[k, m] = np.where(tk.valid[:, c, None], to_local(tk.xy[:, c], window.origin, window.heading_rad), 0.0)
    cv = OutsideWindow.of(window, perceived)
    row = {int(v): i for i, v in enumerate(cv.ids)}
    predicted = np.full((M, N_FUTURE, 2), np.nan)
    for m, vid in enumerate(ids):
        if int(vid) in row:
            predicted[m] = cv.future[row[int(vid)]]
    at = {int(v): i for i, v in enumerate(scene0.ids)}
    window_heading = np.array([scene0.heading[at[int(v)]] if int(v) in at else 0.0 for v in window.ids], float)
    return Surroundings(ids=ids, category=near.category[out].astype(np.int8), size=near.size[out].astype(float),
                        xy0=to_local(near.xy[out].reshape(-1, 2), window.origin, window.heading_rad),
                        heading_rad=near.heading[out].astype(float), true=true, true_valid=true_valid,
                        predicted=predicted, window_heading_rad=window_heading,
                        checked_ids=near.ids.astype(np.int64))
