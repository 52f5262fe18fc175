"""One number per candidate plan, modelled on nuPlan's PDM-Closed scorer.

Input: the dict of `epgsim.evaluate.safety.plan_safety` for the plan, and ``progress_ref_m``,
the progress of the best plan among the candidates (normally the largest ``progress_m``).

    score = M * (5 * P + 5 * C_ttc + 2 * C_comfort + 2 * C_follow) / 14,  in [0, 1]

multiplicative penalties M (their product):
    0    if the footprints collide and the ego is at fault (``at_fault_collision``; PDM-Closed's
         "no at-fault collisions": a follower that runs into the ego does not zero the plan);
    0.5  if the TTC bound is violated (``ttc_violation``: min TTC < 0.95 s) -- a halving, not
         a 0, because on PREDICTED futures a violation is often a prediction artefact;
    0.5  if ``min_gap_m`` < 2 m (a bumper-to-bumper gap that small, ahead or behind);
weighted sub-scores:
    P         = clip(progress_m / progress_ref_m, 0, 1); 1 when progress_ref_m <= 1 m (nobody
                moves: progress cannot tell plans apart);
    C_ttc     = 1 if the TTC bound holds, else 0 (so a violation costs x0.5 and 5/14); with a
                soft margin ``ttc_soft_s`` (the scenario's ``scoring.ttc_soft_s``; off by
                default), a plan that holds the bound but comes close gets less: C_ttc rises
                linearly from 0 at 0.95 s to 1 at ``ttc_soft_s`` (inf: 1). The TTC *violation*
                (the multiplier and every reported count) stays nuPlan's 0.95 s;
    C_comfort = 1 if ``comfortable`` (all six nuPlan comfort bounds), else 0;
    C_follow  = 1 if max_follower_decel <= 2 m/s^2, 0 if >= 6, linear in between.
"""

from __future__ import annotations

import math

from epgsim.evaluate.safety import SMALL_GAP_M, TTC_THRESHOLD_S, PlanSafety

TTC_PENALTY = 0.5
GAP_PENALTY = 0.5
MIN_REF_PROGRESS_M = 1.0
FOLLOW_OK_MPS2 = 2.0
FOLLOW_BAD_MPS2 = 6.0
WEIGHTS = {"progress": 5.0, "ttc": 5.0, "comfort": 2.0, "follower": 2.0}


def ttc_subscore(safety: PlanSafety, ttc_soft_s: float | None = None) -> float:
    """C_ttc (module docstring): 0 on a violation; else 1, or with the soft margin
    ``ttc_soft_s`` [s] the linear ramp from the 0.95 s bound to it."""
    if safety.ttc_violation:
        return 0.0
    if ttc_soft_s is None:
        return 1.0
    t = float(safety.min_ttc_s)
    if not ttc_soft_s > TTC_THRESHOLD_S:
        raise ValueError(f"ttc_soft_s must be above {TTC_THRESHOLD_S} s, got {ttc_soft_s}")
    return min(max((t - TTC_THRESHOLD_S) / (ttc_soft_s - TTC_THRESHOLD_S), 0.0), 1.0)


def sub_scores(safety: PlanSafety, progress_ref_m: float, ttc_soft_s: float | None = None) -> dict:
    """The multiplier and the four weighted sub-scores (module docstring)."""
    mult = 0.0 if safety.at_fault_collision else 1.0
    if safety.ttc_violation:
        mult *= TTC_PENALTY
    if safety.min_gap_m < SMALL_GAP_M:
        mult *= GAP_PENALTY
    ref = float(progress_ref_m)
    if not math.isfinite(ref) or ref <= MIN_REF_PROGRESS_M:
        prog = 1.0
    else:
        prog = min(max(float(safety.progress_m) / ref, 0.0), 1.0)
    d = float(safety.max_follower_decel_mps2)
    follow = min(max((FOLLOW_BAD_MPS2 - d) / (FOLLOW_BAD_MPS2 - FOLLOW_OK_MPS2), 0.0), 1.0)
    return {
        "multiplier": mult,
        "progress": prog,
        "ttc": ttc_subscore(safety, ttc_soft_s),
        "comfort": 1.0 if safety.comfortable else 0.0,
        "follower": follow,
    }


def plan_score(safety: PlanSafety, progress_ref_m: float, ttc_soft_s: float | None = None) -> float:
    """PDM-Closed-like score in [0, 1] (module docstring)."""
    s = sub_scores(safety, progress_ref_m, ttc_soft_s)
    weighted = sum(WEIGHTS[k] * s[k] for k in WEIGHTS) / sum(WEIGHTS.values())
    return float(s["multiplier"] * weighted)


def best_plan(scores: dict[str, float]) -> str:
    """Name of the highest score; ties (and NaNs, which count as lowest) go to the plan that
    comes first in ``scores``' order."""
    if not scores:
        raise ValueError("no plans to choose from")
    best, best_v = None, -math.inf
    for name, v in scores.items():
        v = float(v)
        if best is None or (not math.isnan(v) and v > best_v):
            best, best_v = name, (v if not math.isnan(v) else -math.inf)
    return best
