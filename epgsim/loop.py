"""The closed loop and the counterfactual step (`epgsim run`, `epgsim compare`).

At each decision (every replanning period once 3 s of history exist):

1. the window of the ego and its neighbours is cut from the recorded scenes;
2. the planner proposes K candidate plans (world frame, exact commands);
3. each predictor forecasts the neighbours under all K plans in ONE batched call;
4. the simulator is branched K times and each plan is played for 5 s: the K true futures;
5. every plan is scored (`epgsim.evaluate.scoring`) on each predictor's futures and on the
   true ones; prediction errors and plan-effect errors are recorded.

Selectors (`epg_mgcn`, `cv`, `keep`, `oracle`) each drive their own closed loop: pick the
best-scoring plan by their futures (`keep` always keeps, `oracle` scores the true branches),
play it for one period, repeat. They run in lockstep on one tree of exact branches: selectors
whose choices so far are identical are in the same state (branching is exact), so they share
the state and its counterfactual step; a group splits when its selectors choose differently.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from epgsim.branching import BranchRunner, make_runner
from epgsim.data.tracks import Tracks
from epgsim.data.windows import N_FUTURE, N_HISTORY, Window, neighbours, to_local
from epgsim.evaluate import safety as S
from epgsim.evaluate.braking import apply_bounds, braking_bounds
from epgsim.evaluate.entrants import far_lane_entrants
from epgsim.evaluate.scoring import best_plan, plan_score
from epgsim.perception import PERCEPTION_RADIUS_M, SAFETY_RADIUS_M, perceived_traffic
from epgsim.scenario import Scenario
from epgsim.sim import KEEP, STEP_S, Scene, make_backend
from planners.base import Planner, check_plans, takes_traffic
from planners.library import EgoPlan

SELECTORS = ("epg_mgcn", "cv", "keep", "oracle")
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

@dataclass(frozen=True)
class OutsideWindow:
    """Perceived vehicles that are not in the predictors' window, extrapolated at constant
    velocity, in the window's local frame. Shapes (M vehicles): ids (M,), xy0 (M, 2) [m] now,
    future (M, F, 2) [m] at t0 + 0.2 s ... t0 + 5 s, size (M, 2) [m]."""

    ids: np.ndarray
    xy0: np.ndarray
    future: np.ndarray
    size: np.ndarray

    @staticmethod
    def of(window: Window, traffic: Scene) -> OutsideWindow:
        out = ~np.isin(traffic.ids, window.ids)
        xy0 = to_local(traffic.xy[out], window.origin, window.heading_rad)
        vel = to_local(traffic.velocity[out], np.zeros(2), window.heading_rad)  # rotated only
        t = STEP_S * np.arange(1, N_FUTURE + 1)
        future = xy0[:, None, :] + vel[:, None, :] * t[None, :, None]
        return OutsideWindow(traffic.ids[out].astype(np.int64), xy0, future, traffic.size[out].astype(float))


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


@dataclass
class Decision:
    """One counterfactual step. Shapes: K plans, N window agents (agent 0 = ego), F = 25.

    plans_local (K, F, 2); true (K, N, F, 2) and true_valid (K, N, F); predicted[name]
    (K, N, F, 2); safety[source][k] a `epgsim.evaluate.safety.PlanSafety`;
    scores[source] (K,), source in predictors + "true"; chosen[selector] = plan name.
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
    safety: dict[str, list[dict]]
    scores: dict[str, np.ndarray]
    true_collision_event: np.ndarray  # (K,) the simulator reported an ego collision in the branch
    ego_path_deviation_m: float  # largest distance between a plan's path and the ego's driven path
    commands: dict[str, tuple]  # plan name -> its EgoCommands
    chosen: dict[str, str] = field(default_factory=dict)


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
    predicted_safety = _predicted_safety(window, plans_local, predicted, OutsideWindow.of(window, traffic), comforts,
                                         scenario.scoring.braking_check, entrants)
    if not early:
        scores = _scores(predicted_safety, scenario.scoring.ttc_soft_s)
        submit({"keep" if sel == "keep" else best_plan(dict(zip(names, scores[sel].tolist())))
                for sel in selectors})

    def finish() -> Decision:
        return _score_step(window, scene0, plans, plans_local, predicted, predicted_safety,
                           [pending[n].result() for n in names], selectors, comforts,
                           scenario.scoring.ttc_soft_s)

    return PendingStep(finish, pending)


def _predicted_safety(window: Window, plans_local: np.ndarray, predicted: dict[str, np.ndarray],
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
            _entrants_at_fault(rows, plans_local, window.size[0], ent, sizes, xy0, comforts)
        out[name] = rows
    return out


def _entrants_at_fault(rows: list[S.PlanSafety], plans_local: np.ndarray, ego_size: np.ndarray, ent: tuple,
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


def _scores(safety: dict[str, list[S.PlanSafety]], ttc_soft_s: float | None = None) -> dict[str, np.ndarray]:
    out = {}
    for src, rows in safety.items():
        ref = max(r.progress_m for r in rows)
        out[src] = np.array([plan_score(r, ref, ttc_soft_s) for r in rows])
    return out


def _score_step(window: Window, scene0: Scene, plans: list[EgoPlan], plans_local: np.ndarray,
                predicted: dict[str, np.ndarray], predicted_safety: dict[str, list[dict]],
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
    for k, (plan, future) in enumerate(zip(plans, futures)):
        events[k] = any((s.collisions == scene0.ego_id).any() for s in future)
        driven = np.array([s.xy[s.ego_index] for s in future])
        deviation = max(deviation, float(np.linalg.norm(driven - plan.future, axis=1).max()))
        tk = Tracks.from_scenes(future, STEP_S)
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
    safety = {**predicted_safety, "true": true_safety}
    scores = _scores(safety, ttc_soft_s)
    flags = plan_flags(plans, comforts)
    return Decision(window.t_s, selectors, window, names, plans_local, flags, true, true_valid, predicted, safety,
                    scores, events, deviation, {p.name: p.commands for p in plans})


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


@dataclass
class _Group:
    """Selectors that have chosen alike so far, so they share one simulation."""
    backend: object
    scenes: list[Scene]
    selectors: tuple[str, ...]
    k: int  # steps played


def _continue_from(backend, snap, last: bool):
    """The handle of a group that goes on from ``snap`` (a snapshot of one of ``backend``'s
    branches): `Backend.continue_from`."""
    return backend.continue_from(snap, last)


@dataclass
class RunResult:
    decisions: list[Decision]
    trajectories: dict[str, list[Scene]]  # per selector: the main-line scenes it drove through
    chosen: dict[str, list[tuple[float, str]]]


def closed_loop(scenario: Scenario, seed: int, planner: Planner, planner_name: str,
                predictors: dict[str, PlanPredictor] | Callable[[], dict[str, PlanPredictor]],
                selectors: tuple[str, ...] = SELECTORS,
                period_s: float = 1.0, progress: Callable[[float], None] | None = None,
                workers: int | None = 1) -> RunResult:
    """Every selector's closed loop over the scenario's duration, on one tree of exact branches.

    Selectors that have chosen alike so far share a simulation (a group). At each decision a
    group splits by the plans its selectors choose, and each part goes on from the state the
    chosen plan's branch reached after one period (`PendingStep.snapshot`), so the main line is
    never played separately. Groups are independent of each other: each starts its next
    decision as soon as its own is scored, while the others' branches still play, which keeps
    the workers busy. Decisions come out in time order, the oracle's group first at each time.

    predictors: by name, or a function that loads them (called while another process warms the
    traffic up). workers: simulation jobs at once (`epgsim.branching.make_runner`; on SUMO the
    world lives in forked node processes, `epgsim.branching.nodes`). The result does not depend on it.
    The world is `run_backend`'s.
    """
    decisions: list[Decision] = []
    chosen: dict[str, list[tuple[float, str]]] = {s: [] for s in selectors}
    period = round(period_s / STEP_S)
    n_steps = round(scenario.duration_s / STEP_S)
    if not 1 <= period <= N_FUTURE:
        raise ValueError(f"period_s must be between {STEP_S} and {N_FUTURE * STEP_S} s, got {period_s}")

    def is_decision(k: int) -> bool:
        return k % period == 0 and k >= N_HISTORY - 1 and k + N_FUTURE <= n_steps

    runner = make_runner(workers, scenario.backend)
    in_flight: deque[tuple[_Group, PendingStep]] = deque()
    tails: list[_Group] = []  # groups past their last decision
    alive: list[_Group] = []  # every group whose handle is still to be closed here
    reported = 0

    def report(k: int) -> None:
        nonlocal reported
        if progress and k > reported:
            progress((k - reported) * STEP_S)
        reported = max(reported, k)

    def go_on(g: _Group) -> None:
        if is_decision(g.k):
            in_flight.append((g, start_counterfactual_step(g.backend, g.scenes, scenario, planner, planner_name,
                                                           predictors, g.selectors, runner, snapshot_at=period)))
        else:
            tails.append(g)

    world = None
    try:
        runner.start()
        world = run_backend(scenario)  # owns the work directory; its simulation runs elsewhere
        first = runner.reset(world, seed)  # the traffic warms up in another process ...
        if callable(predictors):
            predictors = predictors()  # ... while the predictors load here
        g0 = _Group(first.handle(), [first.result()], tuple(selectors), 0)
        alive.append(g0)
        k = 0
        while k < n_steps and not is_decision(k):  # up to the first decision
            k += 1
        if k:
            g0.scenes.extend(runner.advance(g0.backend, [KEEP] * k).result())
            g0.k = k
        report(g0.k)
        go_on(g0)
        while in_flight:
            g, step = in_flight.popleft()
            try:
                d = step.finish()
                by_plan: dict[str, list[str]] = {}
                for sel in g.selectors:
                    name = choose(d, sel)
                    d.chosen[sel] = name
                    chosen[sel].append((d.t_s, name))
                    by_plan.setdefault(name, []).append(sel)
                decisions.append(d)
                # the oracle's part first: its next branches can start before any prediction
                items = sorted(by_plan.items(), key=lambda item: "oracle" not in item[1])
                parts = []
                for i, (name, sels) in enumerate(items):
                    snap, branch_scenes = step.snapshot(name)
                    parts.append(_Group(_continue_from(g.backend, snap, last=i == len(items) - 1),
                                        g.scenes + branch_scenes[:period], tuple(sels), g.k + period))
                    alive.append(parts[-1])
                alive.remove(g)  # its handle went on in the last part
            finally:
                step.close()
            for part in parts:
                go_on(part)
            report(min(h.k for h in [*(h for h, _ in in_flight), *tails]))
        # after the last decision: every group at once, one period at a time
        while any(g.k < n_steps for g in tails):
            moving = [g for g in tails if g.k < n_steps]
            n = [min(period, n_steps - g.k) for g in moving]
            moves = [runner.advance(g.backend, [KEEP] * m) for g, m in zip(moving, n)]
            for g, m, mv in zip(moving, n, moves):
                g.scenes.extend(mv.result())
                g.k += m
            report(min(g.k for g in tails))
        finished = {sel: g.scenes for g in tails for sel in g.selectors}
    finally:  # normally only the groups' handles; after an error also what a decision had made
        try:
            runner.close()
        finally:
            for _, step in in_flight:
                step.close()
            for g in alive:
                g.backend.close()
            if world is not None:
                world.close()
    return RunResult(decisions, finished, chosen)
