"""Simulator backends behind one protocol (`epgsim.sim.base.Backend`)."""

from __future__ import annotations

from epgsim.scenario import Scenario
from epgsim.sim.base import KEEP, STEP_S, Backend, Category, EgoCommand, Scene

__all__ = ["Backend", "Category", "EgoCommand", "KEEP", "STEP_S", "Scene", "make_backend"]


def make_backend(scenario: Scenario, collisions: str = "all") -> Backend:
    """The backend the scenario names (imports the simulator only when needed).

    collisions: "all" reports every collision in `Scene.collisions`; "ego" only those of the
    ego (SUMO then skips its own all-vehicle check: faster, same motion). highway-env always
    reports every collision."""
    if scenario.backend == "sumo":
        from epgsim.sim.sumo import SumoBackend

        return SumoBackend(scenario, collisions=collisions)
    from epgsim.sim.highway import HighwayBackend

    return HighwayBackend(scenario)


def warmup_seconds(scenario: Scenario) -> float:
    """Seconds the backend simulates in `reset` before the first Scene."""
    if scenario.backend == "sumo":
        return scenario.traffic.warmup_s
    from epgsim.sim.highway import MAX_WARMUP_S

    return min(scenario.traffic.warmup_s, MAX_WARMUP_S)
