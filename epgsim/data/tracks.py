"""`Tracks`: an episode's scenes stacked into dense arrays with a validity mask.

The one recorded form of traffic in epgsim: `simulate` writes it as NGSIM CSV, the NGSIM
importer reads CSV into it, and windows are cut from it. World frame and units as in
`epgsim.sim.base`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from epgsim.core import STEP_S, Scene


@dataclass(frozen=True)
class Tracks:
    """T frames (uniform period ``dt_s``) of V vehicles.

    Shapes:
        t (T,) float64 [s]
        ids (V,) int64, sorted ascending; category (V,) int8; size (V, 2) [m] length, width
        xy (T, V, 2) [m] centre; velocity (T, V, 2) [m/s]; heading (T, V) [rad]
        lane (T, V) int16 (from the left, -1 where invalid)
        valid (T, V) bool -- the vehicle exists at that frame (arrays hold 0 elsewhere)
    """

    t: np.ndarray
    ids: np.ndarray
    category: np.ndarray
    size: np.ndarray
    xy: np.ndarray
    velocity: np.ndarray
    heading: np.ndarray
    lane: np.ndarray
    valid: np.ndarray
    dt_s: float = STEP_S
    ego_id: int = 0
    collisions: int = 0
    teleports: int = 0

    @property
    def n_frames(self) -> int:
        return int(self.t.shape[0])

    @property
    def n_vehicles(self) -> int:
        return int(self.ids.shape[0])

    @classmethod
    def from_scenes(cls, scenes: list[Scene], dt_s: float = STEP_S) -> "Tracks":
        if not scenes:
            raise ValueError("no scenes to stack")
        all_ids = np.unique(np.concatenate([s.ids for s in scenes]))  # sorted: a Scene's columns by bisection
        T, V = len(scenes), len(all_ids)
        xy = np.zeros((T, V, 2))
        vel = np.zeros((T, V, 2))
        heading = np.zeros((T, V))
        lane = np.full((T, V), -1, np.int16)
        valid = np.zeros((T, V), bool)
        category = np.zeros(V, np.int8)
        size = np.zeros((V, 2))
        for ti, s in enumerate(scenes):
            cols = np.searchsorted(all_ids, s.ids)
            xy[ti, cols] = s.xy
            vel[ti, cols] = s.velocity
            heading[ti, cols] = s.heading
            lane[ti, cols] = s.lane
            valid[ti, cols] = True
            category[cols] = s.category
            size[cols] = s.size
        return cls(
            t=np.array([s.t for s in scenes]), ids=all_ids.astype(np.int64), category=category, size=size,
            xy=xy, velocity=vel, heading=heading, lane=lane, valid=valid, dt_s=dt_s,
            ego_id=scenes[0].ego_id,
            collisions=int(sum(len(s.collisions) for s in scenes)),
            teleports=int(sum(len(s.teleports) for s in scenes)),
        )
