"""epgsim: a closed-loop highway simulation harness with what-if ego planning.

The Python API (docs/python_api.md), imported lazily so that ``import epgsim`` stays light:

    load_scenario        read and validate a scenario YAML file
    make_backend         the scenario's simulator (SUMO or highway-env) behind one protocol
    load_predictor       EPG-MGCN from a checkpoint ("default"), or constant velocity ("cv")
    load_planner         the scenario's planner (the plan library by default)
    default_predictors   {"epg_mgcn": ..., "cv": ...} as the closed loop uses them
    counterfactual_step  one what-if decision: plans, batched prediction, exact branches, scores
    closed_loop          every selector's closed loop over the scenario's duration
    generate             NGSIM-like training windows (shards and a manifest)
    load_windows         the windows of a dataset directory or NGSIM CSV
    train                train a predictor on windows

It also registers the gymnasium environment ``epgsim/PlanSelect-v0`` (`epgsim.gym_env`): plan
selection for learning agents.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = ("load_scenario", "make_backend", "load_predictor", "load_planner", "default_predictors",
        "counterfactual_step", "closed_loop", "generate", "load_windows", "train")

__all__ = [*_API, "__version__"]


def _register_environments() -> None:
    """``epgsim/PlanSelect-v0`` with gymnasium (`epgsim.gym_env`), when gymnasium is installed."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - a dependency; only a broken install lacks it
        return
    if "epgsim/PlanSelect-v0" not in gymnasium.registry:
        gymnasium.register(id="epgsim/PlanSelect-v0", entry_point="epgsim.gym_env:PlanSelectEnv")


_register_environments()


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module("epgsim.api"), name)
    raise AttributeError(f"module 'epgsim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
