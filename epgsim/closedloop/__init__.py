"""The closed loop: counterfactual steps, every selector's loop, and its reports.

- `step`: one what-if decision (`counterfactual_step`, `Decision`), the run world (`run_backend`);
- `predicted`: the safety and score of every plan on each predictor's futures;
- `loop`: `closed_loop`, every selector's own loop on one tree of exact branches (`RunResult`);
- `report`: summary.json, decisions.csv and the terminal tables, from recorded data only;
- `figures`: the run's figures, from recorded data only.
"""

from __future__ import annotations

from epgsim.closedloop.loop import SELECTORS, RunResult, closed_loop
from epgsim.closedloop.predicted import plan_scores, predicted_safety
from epgsim.closedloop.step import (
    FAR_AHEAD_M,
    PRUNE_BEHIND_M,
    SCENE_RADIUS_M,
    Decision,
    PendingStep,
    PlanFlags,
    PlanPredictor,
    choose,
    counterfactual_step,
    current_window,
    plan_flags,
    run_backend,
    start_counterfactual_step,
)

__all__ = ["FAR_AHEAD_M", "PRUNE_BEHIND_M", "SCENE_RADIUS_M", "SELECTORS", "Decision", "PendingStep", "PlanFlags",
           "PlanPredictor", "RunResult", "choose", "closed_loop", "counterfactual_step", "current_window", "plan_flags",
           "plan_scores", "predicted_safety", "run_backend", "start_counterfactual_step"]
