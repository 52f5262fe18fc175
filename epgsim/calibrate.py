"""Traffic calibrated to real data (`epgsim calibrate`): the drivers' behaviour parameters of a
scenario fitted to real trajectories with optuna.

Objective (smaller is better), from `epgsim.realism`'s measures of the synthetic windows against
the reference's, each distance divided by a typical scale so that the terms weigh alike:

    J = W1(speed) / 1 m/s + W1(acceleration) / 0.5 m/s^2 + W1(time_headway) / 0.5 s
        + W1(space_headway) / 5 m + W1(lane_change_rate) / 1 per km
        + 2 |CV ADE synthetic - CV ADE real| / CV ADE real

(the last term: constant-velocity predictability, whose relative error counts twice: it is what
makes a prediction benchmark easy or hard). A distance without samples counts as `MISSING`.

Search: optuna's TPE sampler, seeded, over `PARAMETERS` (or a subset); each trial simulates
``episodes`` `simulate`-like runs of the scenario with the trial's ``traffic.behaviour`` (the
ego keeps lane and speed; `epgsim.realism.scenario_windows`), from the same seeds every trial,
so trials differ only in their parameters. The result: the best parameters, as a
``traffic.behaviour`` block, and the before/after realism of the calibration reference and of a
judging reference the search never saw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from epgsim import realism as R

#: the calibrated parameters of ``traffic.behaviour`` and their search ranges
PARAMETERS: dict[str, tuple[float, float]] = {
    "time_headway_s": (0.5, 2.0),
    "min_gap_m": (1.0, 4.0),
    "accel_mps2": (0.8, 3.0),
    "decel_mps2": (2.0, 5.0),
    "imperfection": (0.0, 1.0),
    "speed_factor_mean": (0.5, 1.1),
    "speed_factor_dev": (0.02, 0.3),
    "lc_speed_gain": (0.0, 5.0),
}
#: each distance's scale in the objective (module docstring)
SCALES = {"speed": 1.0, "acceleration": 0.5, "time_headway": 0.5, "space_headway": 5.0, "lane_change_rate": 1.0}
CV_WEIGHT = 2.0
#: a term whose distance has no samples on one side
MISSING = 10.0
#: NGSIM's 12 ft lanes, as the real files measure them
NGSIM_LANE_WIDTH_M = 3.6576


def objective(report: dict) -> float:
    """J of one realism report (`epgsim.realism.compare`; module docstring)."""
    j = 0.0
    for q, scale in SCALES.items():
        w = report["wasserstein"][q]
        j += MISSING if w is None or not math.isfinite(w) else w / scale
    p = report["predictability"]["cv_ade"]
    if not (math.isfinite(p["synthetic"]) and math.isfinite(p["real"]) and p["real"] > 0):
        return j + MISSING
    return j + CV_WEIGHT * abs(p["synthetic"] - p["real"]) / p["real"]


def with_behaviour(scenario, params: dict):
    """The scenario with ``params`` in its ``traffic.behaviour`` (validated as a scenario file)."""
    from epgsim.scenario import parse_scenario

    data = scenario.model_dump(mode="json")
    data["traffic"]["behaviour"].update(params)
    s = parse_scenario(data)
    s._source_dir = scenario.source_dir
    return s


@dataclass(frozen=True)
class Calibration:
    """The search's outcome: the best parameters (rounded as written), J of every trial in order,
    and the realism reports (by label) of the scenario before and after on both references."""

    best: dict
    best_objective: float
    trials: list[dict]
    reports: dict


def realism_of(scenario, reference: dict, episodes: int, seed: int) -> dict:
    windows = R.scenario_windows(scenario, episodes, seed)
    if not windows:
        raise ValueError("the scenario gave no windows")
    return R.compare(R.traffic_samples(windows, scenario.road.lane_width_m), reference)


def calibrate(scenario, calibration_ref: dict, judging_ref: dict | None, trials: int, episodes: int, seed: int,
              params: tuple[str, ...] = tuple(PARAMETERS), log: Callable[[str], None] = print) -> Calibration:
    """Fit ``params`` of the scenario's behaviour to ``calibration_ref`` (`epgsim.realism`
    samples of real windows) in ``trials`` optuna trials; report before/after on both references."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    unknown = [p for p in params if p not in PARAMETERS]
    if unknown:
        raise ValueError(f"unknown parameters {unknown}; known: {', '.join(PARAMETERS)}")
    history: list[dict] = []

    def trial_fn(trial) -> float:
        values = {p: round(trial.suggest_float(p, *PARAMETERS[p]), 3) for p in params}
        j = objective(realism_of(with_behaviour(scenario, values), calibration_ref, episodes, seed))
        history.append({"trial": trial.number, "objective": j, **values})
        log(f"trial {trial.number + 1}/{trials}: J = {j:.3f}  " + " ".join(f"{k}={v:g}" for k, v in values.items()))
        return j

    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=seed))
    start = {p: getattr(scenario.traffic.behaviour, p) for p in params}
    study.enqueue_trial({p: float(np.clip(v, *PARAMETERS[p])) for p, v in start.items()})  # the start is trial 0
    study.optimize(trial_fn, n_trials=trials)
    best = {p: round(study.best_params[p], 3) for p in params}
    after = with_behaviour(scenario, best)
    reports = {"before_calibration_part": realism_of(scenario, calibration_ref, episodes, seed),
               "after_calibration_part": realism_of(after, calibration_ref, episodes, seed)}
    if judging_ref is not None:
        reports["before_judging_part"] = realism_of(scenario, judging_ref, episodes, seed)
        reports["after_judging_part"] = realism_of(after, judging_ref, episodes, seed)
    return Calibration(best, float(study.best_value), history, reports)


def summary_rows(reports: dict) -> list[str]:
    """Markdown rows: per report, J, the speed W1, the CV ADEs and their ratio."""
    rows = ["| | J | speed W1 m/s | accel. W1 m/s^2 | time headway W1 s | CV ADE synthetic m | CV ADE real m | "
            "synthetic / real |", "|---|---|---|---|---|---|---|---|"]
    for label, r in reports.items():
        p = r["predictability"]["cv_ade"]
        rows.append(f"| {label.replace('_', ' ')} | {objective(r):.3f} | {r['wasserstein']['speed']:.3f} | "
                    f"{r['wasserstein']['acceleration']:.3f} | {r['wasserstein']['time_headway']:.3f} | "
                    f"{p['synthetic']:.3f} | {p['real']:.3f} | {p['synthetic'] / p['real']:.3f} |")
    return rows
