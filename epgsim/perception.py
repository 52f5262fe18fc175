"""What the ego perceives: the vehicles near it along the road (the closed loop's and the planners' traffic).

Depends on `epgsim.core` only, so that data generation, planners and the closed loop share it.
"""

from __future__ import annotations

import numpy as np

from epgsim.core import Scene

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
