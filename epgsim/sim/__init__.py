"""Simulator backends behind one protocol (`epgsim.sim.base.Backend`)."""

from __future__ import annotations

from epgsim.scenario import Scenario
from epgsim.sim.base import KEEP, STEP_S, Backend, Category, EgoCommand, Scene

__all__ = ["Backend", "Category", "EgoCommand", "KEEP", "STEP_S", "Scene", "make_backend"]


def make_backend(scenario: Scenario) -> Backend:
    """The backend the scenario names (imports the simulator only when needed)."""
    if scenario.backend == "sumo":
        from epgsim.sim.sumo import SumoBackend

        return SumoBackend(scenario)
    from epgsim.sim.highway import HighwayBackend

    return HighwayBackend(scenario)
