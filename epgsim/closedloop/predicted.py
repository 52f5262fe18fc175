"""The safety of every plan on each predictor's futures: what a selector judges a plan by.

The window's agents as predicted (held to their braking bound with the braking-leader check),
the perceived vehicles outside the window at constant velocity, and with the far-lane entrant
check hypothetical copies of the vehicles beyond a lane change's target lane
(docs/closed_loop.md). Numpy only.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from epgsim.core import N_FUTURE, STEP_S
from epgsim.data.windows import Window
from epgsim.evaluate import safety as S
from epgsim.evaluate.braking import apply_bounds, braking_bounds
from epgsim.evaluate.entrants import far_lane_entrants
from epgsim.evaluate.scoring import plan_score
from epgsim.perception import OutsideWindow


def predicted_safety(window: Window, plans_local: np.ndarray, predicted: dict[str, np.ndarray],
                      outside: OutsideWindow | None = None, comforts: list[dict] | None = None,
                      braking_check: bool = False,
                      entrants: tuple[float, float] | None = None) -> dict[str, list[S.PlanSafety]]:
    """Per predictor, the safety of every plan on its predicted futures: the window's agents
    as predicted (with ``braking_check``, the braking agents ahead held to their constant-
    deceleration bound, `epgsim.evaluate.braking`), then the perceived vehicles ``outside`` the
    window at constant velocity. ``entrants`` (lane width [m], the traffic's lane-change
    duration [s]): the far-lane entrant check (`epgsim.evaluate.entrants`), hypothetical copies of
    the vehicles beyond each lane change's target lane, for that plan alone."""
    now = window.history_valid[1:, -1]
    xy0 = np.where(now[:, None], window.history[1:, -1], np.nan)
    valid = np.repeat(now[:, None], N_FUTURE, axis=1)
    sizes = window.size[1:]
    extra = outside is not None and len(outside.ids) > 0
    if extra:
        xy0 = np.concatenate([xy0, outside.xy0])
        valid = np.concatenate([valid, np.ones((len(outside.ids), N_FUTURE), bool)])
        sizes = np.concatenate([sizes, outside.size])
    ent = None
    if entrants is not None:
        both = now & window.history_valid[1:, -2]
        v0 = np.where(both[:, None], (window.history[1:, -1] - window.history[1:, -2]) / STEP_S, np.nan)
        if extra:
            v0 = np.concatenate([v0, (outside.future[:, 0] - outside.xy0) / STEP_S])
        ent = far_lane_entrants(plans_local, xy0, v0, entrants[0], entrants[1], STEP_S)
        valid = np.concatenate([np.broadcast_to(valid, (len(plans_local),) + valid.shape), ent[1]], axis=1)
        xy0 = np.concatenate([xy0, xy0])
        sizes = np.concatenate([sizes, sizes])
    bounds = braking_bounds(window.history, window.history_valid, N_FUTURE, STEP_S) if braking_check else None
    out = {}
    for name, pred in predicted.items():
        if bounds is not None:
            pred = apply_bounds(pred, *bounds)
        others = pred[:, 1:]
        if extra:
            others = np.concatenate([others, np.broadcast_to(outside.future, (len(pred),) + outside.future.shape)], 1)
        if ent is not None:
            others = np.concatenate([others, ent[0]], 1)
        rows = S.plan_safety_batch(plans_local, window.size[0], others, sizes, valid,
                                   ego_xy0=np.zeros(2), others_xy0=xy0, dt=STEP_S, ego_comfort=comforts)
        if ent is not None:
            entrants_at_fault(rows, plans_local, window.size[0], ent, sizes, xy0, comforts)
        out[name] = rows
    return out


def entrants_at_fault(rows: list[S.PlanSafety], plans_local: np.ndarray, ego_size: np.ndarray, ent: tuple,
                       sizes: np.ndarray, xy0: np.ndarray, comforts: list[dict] | None) -> None:
    """Make a plan that meets a far-lane entrant (`epgsim.evaluate.entrants`) an at-fault
    collision: in a simultaneous merge neither driver has the right of way, and which of two
    equal lateral speeds is the larger is an accident of rounding. ``sizes`` and ``xy0`` hold
    the originals then the copies (the second half)."""
    m = len(sizes) // 2
    hits = S.plan_safety_batch(plans_local, ego_size, ent[0], sizes[m:], ent[1], ego_xy0=np.zeros(2),
                               others_xy0=xy0[m:], dt=STEP_S, ego_comfort=comforts)
    for k, (row, hit, plan_valid) in enumerate(zip(rows, hits, ent[1])):
        # a plan's copies exist from its first step on (at t0 each copy sits on its original,
        # which the plan's own safety already has): a hit counts only for a plan with copies
        # and after t0
        if hit.collided and hit.collision_step > 0 and plan_valid.any() and not row.at_fault_collision:
            rows[k] = replace(row, at_fault_collision=True, at_fault_collision_time_s=hit.collision_time_s)


def plan_scores(safety: dict[str, list[S.PlanSafety]], ttc_soft_s: float | None = None) -> dict[str, np.ndarray]:
    """Per source, the score of every plan (`epgsim.evaluate.scoring.plan_score`), its progress
    judged against the best plan's of the same source."""
    out = {}
    for src, rows in safety.items():
        ref = max(r.progress_m for r in rows)
        out[src] = np.array([plan_score(r, ref, ttc_soft_s) for r in rows])
    return out
