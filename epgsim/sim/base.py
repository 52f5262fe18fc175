"""The backend seam: the `Backend` protocol that every traffic simulator implements.

The world frame, `Scene` and `EgoCommand` are defined in `epgsim.core` (re-exported here).
Only the modules under ``epgsim/sim/`` import a simulator.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from epgsim.core import CATEGORY_NAMES, KEEP, N_FUTURE, N_HISTORY, STEP_S, Category, EgoCommand, Scene
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry

__all__ = ["Backend", "CATEGORY_NAMES", "Category", "EgoCommand", "EgoLimits", "EgoState", "KEEP",
           "N_FUTURE", "N_HISTORY", "RoadGeometry", "STEP_S", "Scene"]


@runtime_checkable
class Backend(Protocol):
    """A traffic simulator behind one interface.

    ``reset(seed)`` builds the traffic, warms it up, inserts the ego in the middle of it and
    returns the first Scene; ``step(command)`` advances `STEP_S`; ``branch()`` returns an exact
    and independent copy of the current state (the same commands played on the original and on
    the copy give identical scenes, bit for bit); ``close()`` frees the simulator.
    """

    name: str
    limits: EgoLimits  # the ego's comfort limits

    @property
    def ego_state(self) -> EgoState:
        """The ego's exact kinematic state (plans are realised from it)."""

    @property
    def road_geometry(self) -> RoadGeometry: ...

    def reset(self, seed: int) -> Scene: ...

    def step(self, command: EgoCommand) -> Scene: ...

    def branch(self) -> "Backend": ...

    def close(self) -> None: ...
