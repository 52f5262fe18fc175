"""The closed loop (`epgsim run`): every selector drives its own loop on one tree of exact branches.

Selectors (`epg_mgcn`, `cv`, `keep`, `oracle`) each drive their own closed loop: pick the
best-scoring plan by their futures (`keep` always keeps, `oracle` scores the true branches),
play it for one period, repeat. They run in lockstep on one tree of exact branches: selectors
whose choices so far are identical are in the same state (branching is exact), so they share
the state and its counterfactual step; a group splits when its selectors choose differently.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from epgsim.branching import make_runner
from epgsim.closedloop.step import Decision, PendingStep, PlanPredictor, choose, run_backend, start_counterfactual_step
from epgsim.core import KEEP, N_FUTURE, N_HISTORY, STEP_S, Scene
from epgsim.scenario import Scenario
from epgsim.sim import backend_class
from planners.base import Planner

SELECTORS = ("epg_mgcn", "cv", "keep", "oracle")


@dataclass
class _Group:
    """Selectors that have chosen alike so far, so they share one simulation."""
    backend: object
    scenes: list[Scene]
    selectors: tuple[str, ...]
    k: int  # steps played


@dataclass(frozen=True)
class RunResult:
    """Every decision of a run (in time order, the oracle's group first at each time), each
    selector's main line and its choices [(t [s], plan name)]."""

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

    runner = make_runner(workers, backend_class(scenario.backend).forks_live)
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
                    parts.append(_Group(g.backend.continue_from(snap, last=i == len(items) - 1),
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
