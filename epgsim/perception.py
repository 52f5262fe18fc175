"""What the ego perceives: the vehicles near it along the road (the closed loop's and the planners' traffic).

Depends on `epgsim.core` and windows only, so that data generation, planners and the closed loop share it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from epgsim.core import N_FUTURE, STEP_S, Scene
from epgsim.data.windows import Window, to_local

SAFETY_RADIUS_M = 60.0  # true safety is judged against every vehicle this close to the ego at t0
#: what the ego perceives [m along the road, ahead and behind]: the planner's traffic and the
#: vehicles of the predicted safety check. The predictors see only their window (+/-27.4 m, the
#: paper's +/-90 ft); a perceived vehicle outside it is extrapolated at constant velocity.
#: Without it a slow leader 30-60 m ahead is invisible to the plan and its predicted safety,
#: and an ego at 17 m/s closes 30 m on a stopped car in under 2 s.
PERCEPTION_RADIUS_M = SAFETY_RADIUS_M

def perceived_traffic(scene: Scene, radius_m: float = PERCEPTION_RADIUS_M) -> Scene:
    """The vehicles within ``radius_m`` along the road of the ego in ``scene`` (world frame,
    the ego not among them: ``ego_id`` -1), as a planner's ``traffic`` (`planners.base.Planner`)."""
    e = scene.ego_index
    near = (np.abs(scene.xy[:, 0] - scene.xy[e, 0]) <= radius_m) & (scene.ids != scene.ego_id)
    return Scene(t=scene.t, ids=scene.ids[near], category=scene.category[near], xy=scene.xy[near],
                 velocity=scene.velocity[near], heading=scene.heading[near], size=scene.size[near],
                 lane=scene.lane[near], ego_id=-1)


@dataclass(frozen=True)
class OutsideWindow:
    """Perceived vehicles that are not in the predictors' window, extrapolated at constant
    velocity, in the window's local frame. Shapes (M vehicles): ids (M,), xy0 (M, 2) [m] now,
    future (M, F, 2) [m] at t0 + 0.2 s ... t0 + 5 s, size (M, 2) [m]."""

    ids: np.ndarray
    xy0: np.ndarray
    future: np.ndarray
    size: np.ndarray

    @staticmethod
    def of(window: Window, traffic: Scene) -> OutsideWindow:
        out = ~np.isin(traffic.ids, window.ids)
        xy0 = to_local(traffic.xy[out], window.origin, window.heading_rad)
        vel = to_local(traffic.velocity[out], np.zeros(2), window.heading_rad)  # rotated only
        t = STEP_S * np.arange(1, N_FUTURE + 1)
        future = xy0[:, None, :] + vel[:, None, :] * t[None, :, None]
        return OutsideWindow(traffic.ids[out].astype(np.int64), xy0, future, traffic.size[out].astype(float))
