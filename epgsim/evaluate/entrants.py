"""The far-lane entrant check: a lane change scored against the vehicles beyond its target lane.

A lane change from the ego's lane into the next one can meet a vehicle that changes into that
same lane from the far side at the same moment. No forecast made before that vehicle starts
to move sideways shows it (the default scenario's seed 101 had exactly this
collision at 53 s, with a car two lanes over that began its change 0.2 s after the ego's
decision). Drivers are taught to look at the lane beyond for this reason. With
``scoring.entrant_check`` on, every plan whose path ends half a lane or more to one side (its
target lane: the nearest lane centre there) is also scored against a hypothetical copy of each
perceived vehicle in the lane beyond its target lane, which changes into the target lane now:
its speed along the road kept, its lateral offset moved one lane towards the ego along a
minimum-jerk profile of the traffic's lane-change
duration. The copies join the plan's predicted futures only (the other plans' copies are
invalid), for every predictor alike; the originals stay as predicted. A copy that the plan runs
into counts like any predicted agent (collision, TTC, gap), so a lane change beside such a
vehicle scores as a collision. Off by default.

Frame: the window's local frame (metres, x along the road, y to the left, the ego at the origin
now); the lanes are placed relative to the ego's present lateral position, whole lane widths
apart (the ego is at its lane's centre at a decision unless it is changing lanes then).
"""

from __future__ import annotations

import numpy as np

from epgsim.core import min_jerk


def far_lane_entrants(plans_local: np.ndarray, xy0: np.ndarray, v0: np.ndarray, lane_width_m: float,
                      lane_change_s: float, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The hypothetical entrants' futures for K plans among M perceived vehicles.

    plans_local (K, F, 2): the ego's plans; xy0 (M, 2), v0 (M, 2): the vehicles' positions and
    velocities now (NaN rows: absent). Returns futures (K, M, F, 2) [m] at dt, 2 dt, ... F dt and
    valid (K, M, F): True for plan k and vehicle m when plan k ends at least half a lane to one
    side (direction d; its target lane n >= 1 lanes over, the nearest lane centre to its end)
    and m's lateral offset lies within half a lane of (n + 1) d lane widths (the lane beyond the
    target lane). The entrant's y moves by -d lane widths over lane_change_s.
    """
    plans_local = np.asarray(plans_local, float)
    xy0 = np.asarray(xy0, float).reshape(-1, 2)
    v0 = np.asarray(v0, float).reshape(-1, 2)
    K, F = plans_local.shape[:2]
    M = xy0.shape[0]
    t = dt_s * np.arange(1, F + 1)
    end_y = plans_local[:, -1, 1]
    side = np.sign(end_y) * (np.abs(end_y) >= lane_width_m / 2.0)  # (K,) -1, 0, +1
    lanes_over = np.maximum(1, np.round(np.abs(end_y) / lane_width_m))  # (K,) the target lane
    present = np.isfinite(xy0).all(-1) & np.isfinite(v0).all(-1)
    x = np.where(present[:, None], xy0[:, None, 0] + v0[:, None, 0] * t[None], 0.0)  # (M, F)
    y0 = np.where(present, xy0[:, 1], np.nan)
    shift = min_jerk(t / lane_change_s) * lane_width_m  # (F,)
    futures = np.zeros((K, M, F, 2))
    valid = np.zeros((K, M, F), bool)
    for k in range(K):
        d = side[k]
        if d == 0:
            continue
        far = present & (np.abs(y0 - (lanes_over[k] + 1) * d * lane_width_m) < lane_width_m / 2.0)
        futures[k, :, :, 0] = x
        futures[k, :, :, 1] = np.where(far[:, None], y0[:, None] - d * shift[None], 0.0)
        valid[k] = far[:, None]
    return futures, valid
