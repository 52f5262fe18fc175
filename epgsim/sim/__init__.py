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


def warmup_seconds(scenario: Scenario) -> float:
    """Seconds the backend simulates in `reset` before the first Scene."""
    if scenario.backend == "sumo":
        return scenario.traffic.warmup_s
    from epgsim.sim.highway import MAX_WARMUP_S

    return min(scenario.traffic.warmup_s, MAX_WARMUP_S)
