"""Simulator backends behind one protocol (`epgsim.sim.base.Backend`).

`BACKENDS` names every backend a scenario's ``backend`` field may name, as ``module:Class``;
the class is imported only when a scenario uses it (`backend_class`). A third backend is one
more entry here and one more value of the scenario schema's ``backend`` field.
"""

from __future__ import annotations

import importlib

from epgsim.scenario import Scenario
from epgsim.sim.base import KEEP, STEP_S, Backend, Category, EgoCommand, Scene

__all__ = ["BACKENDS", "Backend", "Category", "EgoCommand", "KEEP", "STEP_S", "Scene", "backend_class", "make_backend",
           "warmup_seconds"]

#: scenario ``backend`` name -> the class implementing `Backend`
BACKENDS: dict[str, str] = {
    "sumo": "epgsim.sim.sumo:SumoBackend",
    "highway_env": "epgsim.sim.highway:HighwayBackend",
}


def backend_class(name: str) -> type:
    """The class of backend ``name`` (imports its simulator)."""
    module, _, cls = BACKENDS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def make_backend(scenario: Scenario, collisions: str = "all") -> Backend:
    """The backend the scenario names (imports the simulator only when needed).

    collisions: "all" reports every collision in `Scene.collisions`; "ego" only those of the
    ego (SUMO then skips its own all-vehicle check: faster, same motion). highway-env always
    reports every collision."""
    return backend_class(scenario.backend)(scenario, collisions=collisions)


def warmup_seconds(scenario: Scenario) -> float:
    """Seconds the backend simulates in `reset` before the first Scene."""
    return backend_class(scenario.backend).warmup_seconds(scenario)
