"""The counterfactual step: one what-if decision (`epgsim compare`, and every decision of `epgsim run`).

At each decision (every replanning period once 3 s of history exist):

1. the window of the ego and its neighbours is cut from the recorded scenes;
2. the planner proposes K candidate plans (world frame, exact commands);
3. each predictor forecasts the neighbours under all K plans in ONE batched call;
4. the simulator is branched K times and each plan is played for 5 s: the K true futures;
5. every plan is scored (`epgsim.evaluate.scoring`) on each predictor's futures and on the
   true ones; prediction errors and plan-effect errors are recorded.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from epgsim.branching import BranchRunner
from epgsim.closedloop.predicted import plan_scores, predicted_safety
from epgsim.closedloop.surroundings import Surroundings, surroundings_of
from epgsim.core import N_FUTURE, N_HISTORY, STEP_S, Scene
from epgsim.data.tracks import Tracks
from epgsim.data.windows import Window, neighbours, to_local
from epgsim.evaluate import safety as S
from epgsim.evaluate.scoring import best_plan
from epgsim.perception import SAFETY_RADIUS_M, OutsideWindow, perceived_traffic
from epgsim.scenario import Scenario
from epgsim.sim import make_backend
from planners.base import Planner, check_plans, takes_traffic
from planners.library import EgoPlan

#: the world of `epgsim run` / `epgsim compare` (SUMO): vehicles this far [m] behind the ego are
#: taken out (`SumoBackend.prune_behind_m`). A vehicle 300 m behind would need 55 m/s more
#: than the ego to reach the 27 m neighbourhood within the 5 s horizon; in the default scenario
#: this removes about 70-200 of 450-540 vehicles, and reloads and steps cost about as much less.
PRUNE_BEHIND_M = 300.0
#: Scenes of the run world (main line and branches alike) hold the vehicles this close [m]
SCENE_RADIUS_M = SAFETY_RADIUS_M + 40.0
#: the run world's branch tails: after the replanning period (the part of a branch that the
#: main line may go on from), a counterfactual branch takes out the vehicles whose front bumper
#: is this far [m] ahead of where the ego was at the decision (`SumoBackend.far_ahead_m`,
#: `epgsim.branching.play`'s ``narrow_at``). Vehicles only move forward, and in the 5 s horizon
#: an ego below 46 m/s ends less than 230 m on, with its Scene reaching 120 m further: no
#: vehicle taken out could have been in a Scene of the branch. It saves about two thirds of the
#: tail's SUMO steps (most of the ~400 vehicles are the queue ahead at the bottleneck). Every
#: branch of a decision takes out the same vehicles at the same step, so the plans' worlds stay
#: alike; but SUMO draws its drivers' random imperfection per lane, front to back, so the draws
#: behind a removed vehicle shift: a sample of the same traffic with other random numbers
#: (measured, results/bench/branch_tail.json).
FAR_AHEAD_M = 350.0


def run_backend(scenario: Scenario):
    """The backend of the closed loop: only the ego's collisions reported (SUMO's own check
    off: same motion, faster), vehicles far behind the ego taken out (`PRUNE_BEHIND_M`), and
    far ahead in the tails of the counterfactual branches (`FAR_AHEAD_M`), Scenes of the
    vehicles within 100 m of the ego."""
    backend = make_backend(scenario, collisions="ego")
    backend.configure_closed_loop(PRUNE_BEHIND_M, FAR_AHEAD_M, SCENE_RADIUS_M)
    return backend

#: (window, plans (K, 25, 2) local) -> predicted futures (K, N, 25, 2) local, agent 0 = the plan
PlanPredictor = Callable[[Window, np.ndarray], np.ndarray]


def current_window(scenes: list[Scene], scenario: Scenario, scene_id: str = "") -> Window:
    """The ego's window at the last scene: 16 frames of history, no future (zeros, invalid)."""
    tracks = Tracks.from_scenes(scenes[-N_HISTORY:], STEP_S)
    t = tracks.n_frames - 1
    ego = int(np.flatnonzero(tracks.ids == tracks.ego_id)[0])
    nb = scenario.neighbourhood
    cols = np.concatenate([[ego], neighbours(tracks, t, ego, nb.longitudinal_m, nb.adjacent_lanes)]).astype(np.int64)
    origin = tracks.xy[t, ego].copy()
    mask = tracks.valid[:, cols].T
    hist = to_local(np.swapaxes(tracks.xy[:, cols], 0, 1), origin, 0.0)
    hist[~mask] = 0.0
    n = cols.size
    return Window(
        history=hist, history_valid=mask.copy(), future=np.zeros((n, N_FUTURE, 2)),
        future_valid=np.zeros((n, N_FUTURE), bool), category=tracks.category[cols].astype(np.int8),
        ids=tracks.ids[cols].astype(np.int64), size=tracks.size[cols].astype(float),
        lane=tracks.lane[t, cols].astype(np.int16), ego_plan=np.zeros((N_FUTURE, 2)), origin=origin,
        heading_rad=0.0, t_s=float(tracks.t[t]), kind="planned", frame=t, scene_id=scene_id, source="loop",
    )


@dataclass(frozen=True)
class Decision:
    """One counterfactual step. Shapes: K plans, N window agents (agent 0 = ego), F = 25.

    plans_local (K, F, 2); true (K, N, F, 2) and true_valid (K, N, F); predicted[name]
    (K, N, F, 2); safety[source][k] a `epgsim.evaluate.safety.PlanSafety`;
    scores[source] (K,), source in predictors + "true"; chosen[selector] = plan name;
    surroundings: the vehicles the safety checks judged that are not window agents (for figures).
    """

    t_s: float
    selectors: tuple[str, ...]
    window: Window
    plan_names: tuple[str, ...]
    plans_local: np.ndarray
    plan_flags: list[PlanFlags]
    true: np.ndarray
    true_valid: np.ndarray
    predicted: dict[str, np.ndarray]
    safety: dict[str, list[S.PlanSafety]]
    scores: dict[str, np.ndarray]
    true_collision_event: np.ndarray  # (K,) the simulator reported an ego collision in the branch
    ego_path_deviation_m: float  # largest distance between a plan's path and the ego's driven path
    commands: dict[str, tuple]  # plan name -> its EgoCommands
    chosen: dict[str, str] = field(default_factory=dict)
    surroundings: Surroundings | None = None


def counterfactual_step(backend, scenes: list[Scene], scenario: Scenario, planner: Planner, planner_name: str,
                        predictors: dict[str, PlanPredictor], selectors: tuple[str, ...] = (),
                        runner: BranchRunner | None = None) -> Decision:
    """Plans, one batched prediction per predictor, K exact branches played for 5 s, scores."""
    return start_counterfactual_step(backend, scenes, scenario, planner, planner_name, predictors, selectors,
                                     runner).finish()


class PendingStep:
    """A started counterfactual step (`start_counterfactual_step`): `finish` waits for the
    branches and scores; `snapshot` gives the state after ``snapshot_at`` steps of a plan
    that a selector of the step chose (so the main line need not play those steps again)."""

    def __init__(self, finish: Callable[[], Decision], pending: dict[str, object]):
        self._finish, self._pending, self._decision = finish, pending, None

    def finish(self) -> Decision:
        if self._decision is None:
            self._decision = self._finish()
        return self._decision

    def snapshot(self, plan: str):
        """(handle at the snapshot step, that branch's Scenes up to it); the caller owns the
        handle. Raises if that branch kept no snapshot."""
        p = self._pending.pop(plan)
        snap = p.snapshot()
        if snap is None:
            raise RuntimeError(f"the branch of plan {plan!r} kept no snapshot")
        return snap, p.result()

    def close(self) -> None:
        """Discard the snapshots nobody took (their state files too). Idempotent."""
        for p in self._pending.values():
            try:
                snap = p.snapshot()
            except Exception:  # the branch itself failed: nothing to discard
                continue
            if snap is not None:
                snap.discard()
        self._pending.clear()


def start_counterfactual_step(backend, scenes: list[Scene], scenario: Scenario, planner: Planner,
                              planner_name: str, predictors: dict[str, PlanPredictor],
                              selectors: tuple[str, ...] = (), runner: BranchRunner | None = None,
                              snapshot_at: int | None = None) -> PendingStep:
    """`counterfactual_step` in two halves: this one proposes the plans, predicts, and hands the
    K branches to ``runner`` (they may play in other processes meanwhile); the returned step
    waits for them and scores. Several steps can be started before the first is finished, so
    that all their branches play at once. With ``snapshot_at``, the branches of the plans that
    ``selectors`` may choose (known from the predictions; all of them for the oracle) keep a
    snapshot of their state after that many steps, and from then on every branch plays without
    the vehicles far ahead (`FAR_AHEAD_M`); without it, the branches play in full."""
    runner = runner or BranchRunner()
    window = current_window(scenes, scenario)
    scene0 = scenes[-1]
    ego = backend.ego_state
    traffic = perceived_traffic(scene0)
    extra = {"traffic": traffic} if takes_traffic(planner) else {}
    plans: list[EgoPlan] = check_plans(planner.propose(window, ego, backend.road_geometry, backend.limits, **extra),
                                       planner_name)
    names = [p.name for p in plans]
    plans_local = np.stack([to_local(p.future, window.origin, window.heading_rad) for p in plans])
    pending: dict[str, object] = {}

    def submit(keep_state: set[str]) -> None:
        handles = []
        try:
            for _ in plans:
                handles.append(backend.branch())
                handles[-1].scene_radius_m = SCENE_RADIUS_M
            played = runner.submit_group(handles, [p.commands for p in plans],
                                         [snapshot_at if n in keep_state else None for n in names],
                                         narrow_at=snapshot_at)
        except BaseException:
            for b in handles:
                b.close()
            raise
        pending.update(zip(names, played))

    # the branches start as early as possible: before the predictions when the snapshots to
    # keep do not depend on them (none asked for, or the oracle's: every plan)
    early = snapshot_at is None or "oracle" in selectors
    if early:
        submit(set(names) if snapshot_at is not None else set())
    predicted = {name: pred(window, plans_local) for name, pred in predictors.items()}
    comforts = S.plan_comfort(plans_local, np.zeros(2), STEP_S)  # the same on every future
    entrants = ((scenario.road.lane_width_m, scenario.traffic.behaviour.lane_change_duration_s)
                if scenario.scoring.entrant_check else None)
    on_forecasts = predicted_safety(window, plans_local, predicted, OutsideWindow.of(window, traffic), comforts,
                                    scenario.scoring.braking_check, entrants)
    if not early:
        scores = plan_scores(on_forecasts, scenario.scoring.ttc_soft_s)
        submit({"keep" if sel == "keep" else best_plan(dict(zip(names, scores[sel].tolist())))
                for sel in selectors})

    def finish() -> Decision:
        return _score_step(window, scene0, plans, plans_local, predicted, on_forecasts,
                           [pending[n].result() for n in names], selectors, comforts,
                           scenario.scoring.ttc_soft_s)

    return PendingStep(finish, pending)


def _score_step(window: Window, scene0: Scene, plans: list[EgoPlan], plans_local: np.ndarray,
                predicted: dict[str, np.ndarray], on_forecasts: dict[str, list[S.PlanSafety]],
                futures: list[list[Scene]], selectors: tuple[str, ...], comforts: list[dict],
                ttc_soft_s: float | None = None) -> Decision:
    names = tuple(p.name for p in plans)
    K, N = len(plans), window.n_agents
    true = np.zeros((K, N, N_FUTURE, 2))
    true_valid = np.zeros((K, N, N_FUTURE), bool)
    events = np.zeros(K, bool)
    deviation = 0.0
    sizes = window.size
    # true safety: every vehicle near the ego at t0 (not only the window's agents), on each
    # branch while its scenes hold it
    near = perceived_traffic(scene0, SAFETY_RADIUS_M)
    M = len(near)
    near_xy = np.zeros((K, M, N_FUTURE, 2))
    near_valid = np.zeros((K, M, N_FUTURE), bool)
    branch_tracks = []
    for k, (plan, future) in enumerate(zip(plans, futures)):
        events[k] = any((s.collisions == scene0.ego_id).any() for s in future)
        driven = np.array([s.xy[s.ego_index] for s in future])
        deviation = max(deviation, float(np.linalg.norm(driven - plan.future, axis=1).max()))
        tk = Tracks.from_scenes(future, STEP_S)
        branch_tracks.append(tk)
        col = {int(v): i for i, v in enumerate(tk.ids)}
        for j, vid in enumerate(window.ids):
            c = col.get(int(vid))
            if c is not None:
                true_valid[k, j] = tk.valid[:, c]
                true[k, j] = np.where(tk.valid[:, c, None], to_local(tk.xy[:, c], window.origin, window.heading_rad), 0.0)
        for m, vid in enumerate(near.ids):
            c = col.get(int(vid))
            if c is not None:
                near_valid[k, m] = tk.valid[:, c]
                near_xy[k, m] = to_local(tk.xy[:, c], window.origin, window.heading_rad)
    true_safety = S.plan_safety_batch(plans_local, sizes[0], near_xy, near.size.reshape(-1, 2), near_valid,
                                      ego_xy0=np.zeros(2), dt=STEP_S, ego_comfort=comforts,
                                      others_xy0=to_local(near.xy.reshape(-1, 2), window.origin, window.heading_rad))
    safety = {**on_forecasts, "true": true_safety}
    scores = plan_scores(safety, ttc_soft_s)
    flags = plan_flags(plans, comforts)
    return Decision(window.t_s, selectors, window, names, plans_local, flags, true, true_valid, predicted, safety,
                    scores, events, deviation, {p.name: p.commands for p in plans},
                    surroundings=surroundings_of(window, scene0, near, perceived_traffic(scene0), branch_tracks))


@dataclass(frozen=True)
class PlanFlags:
    """What a plan did not do as asked (`plan_flags`)."""

    leaves_road: bool  # a lane change beyond the mainline, not executed
    breaks_comfort: bool  # an acceleration clipped to the ego's limits, or a path outside nuPlan's comfort bounds

    def to_dict(self) -> dict:
        return {"leaves_road": self.leaves_road, "breaks_comfort": self.breaks_comfort}


def plan_flags(plans, comforts: list[dict]) -> list[PlanFlags]:
    """Per plan: ``leaves_road`` (the planner's flag: a lane change beyond the mainline, not
    executed) and ``breaks_comfort``: the planner's flag (the library's: an acceleration outside
    the ego's limits, clipped to them) or the plan's path, from the ego's position now, outside
    one of nuPlan's comfort bounds (``comforts``: `safety.plan_comfort`, which also enters the
    plan's score; e.g. a lane change in 1.5 s at 20 m/s, its lateral acceleration near 9 m/s^2).
    The plans are played as realised: the flags inform (decisions.csv), the score judges."""
    return [PlanFlags(leaves_road=bool(p.leaves_road), breaks_comfort=bool(p.breaks_comfort or not c["comfortable"]))
            for p, c in zip(plans, comforts)]


def choose(decision: Decision, selector: str) -> str:
    names = list(decision.plan_names)
    if selector == "keep":
        return "keep"
    source = "true" if selector == "oracle" else selector
    return best_plan(dict(zip(names, decision.scores[source].tolist())))


