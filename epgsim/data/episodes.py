"""One training-data episode: drive the ego through traffic with drawn plans, cut windows.

An episode (deterministic in scenario and seed):

1. the traffic is varied from the seed (``generation.vary_traffic``: demand x U(0.8, 1.1),
   bottleneck speed U(5, 12) m/s, driver imperfection U(``generation.imperfection_range``),
   by default U(0.3, 0.8)), so that 200 episodes
   cover free-flowing to stop-and-go traffic;
2. every ``decision_period_s`` the ego either drives naturally (holds the speed of its lane's
   traffic, IDM-capped behind its leader) or, with probability ``planned_share``, plays a plan
   drawn from the library with random magnitude and timing (`planners.library.random_plan`);
   lane changes are drawn only into gaps of at least 3 m, and longitudinal commands stay
   IDM-capped so that the data hold reactions, not crashes;
3. at each decision the simulator is also branched ``branches_per_decision`` times and another
   drawn plan is played for 5 s: the same history with a different ego future, the
   counterfactual pairs a real log cannot have (``branch_plans: library``: instead, one branch
   per plan of the scenario's library, each realised as the closed loop realises its candidates,
   `_library_windows`). On SUMO a branch plays in a forked child of the live simulation
   (`play_branch`), never from a saved state: a reload restarts the other vehicles' lane
   changes under way (`epgsim.branching.nodes`), in the branch and in the main line alike;
4. windows (`epgsim.data.windows`): the ego's at every frame of the main line (``planned`` when
   its 5 s future contains a drawn plan, else ``natural``), one per branch (``planned``), and
   ``natural`` windows of the other vehicles near the ego (any vehicle with a full window can
   serve as ego).
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Sequence

import numpy as np

from epgsim.branching.forking import collect, fork_call
from epgsim.data.family import draw_scenario
from epgsim.data.tracks import Tracks
from epgsim.data.windows import N_FUTURE, N_HISTORY, Window, cut_windows
from epgsim.perception import perceived_traffic
from epgsim.scenario import Scenario
from epgsim.sim import STEP_S, EgoCommand, Scene, make_backend
from planners.library import KINDS, Plan, random_plan

LANE_CHANGE_GAP_M = 3.0


def vary_traffic(s: Scenario, rng: np.random.Generator) -> Scenario:
    """The scenario with this episode's demand, bottleneck speed and driver imperfection."""
    from epgsim.scenario import demand_per_lane_vph

    scale = float(rng.uniform(0.8, 1.1))
    demand = [round(d * scale, 1) for d in demand_per_lane_vph(s)]
    road = s.road
    if road.bottleneck is not None:
        road = road.model_copy(update={"bottleneck": road.bottleneck.model_copy(
            update={"speed_limit_mps": round(float(rng.uniform(5.0, 12.0)), 2)})})
    lo, hi = s.generation.imperfection_range
    behaviour = s.traffic.behaviour.model_copy(update={"imperfection": round(float(rng.uniform(lo, hi)), 3)})
    traffic = s.traffic.model_copy(update={"demand_vph_per_lane": demand, "behaviour": behaviour})
    return s.model_copy(update={"road": road, "traffic": traffic})


def _gap_ok(scene: Scene, lane_change: int, ego_lane: int) -> bool:
    """Room in the target lane: bumper gaps of at least LANE_CHANGE_GAP_M ahead and behind."""
    target = ego_lane - lane_change
    e = scene.ego_index
    ex, el = scene.xy[e, 0], scene.size[e, 0]
    m = (scene.lane == target) & (scene.ids != scene.ego_id)
    gaps = np.abs(scene.xy[m, 0] - ex) - (scene.size[m, 0] + el) / 2.0
    return bool(target >= 0 and (gaps >= LANE_CHANGE_GAP_M).all())


def _draw_plan(rng: np.random.Generator, scene: Scene, n_lanes: int) -> Plan:
    e = scene.ego_index
    lane = int(scene.lane[e])
    for _ in range(4):
        p = random_plan(rng)
        if p.lane_change == 0:
            return p
        if 0 <= lane - p.lane_change < n_lanes and _gap_ok(scene, p.lane_change, lane):
            return p
    return random_plan(rng, kinds=tuple(k for k, (_, lc) in KINDS.items() if lc == 0))


def _capped(cmds: list[EgoCommand]) -> list[EgoCommand]:
    return [replace(c, follow_leader=True) for c in cmds]


def _natural(scene: Scene) -> list[EgoCommand]:
    e = scene.ego_index
    same = (scene.lane == scene.lane[e]) & (np.abs(scene.xy[:, 0] - scene.xy[e, 0]) < 80.0)
    v = float(np.median(scene.velocity[same, 0])) if same.any() else float(scene.velocity[e, 0])
    return [EgoCommand(target_speed=max(v, 0.0), follow_leader=True)] * round_steps(5.0)


def branches_per_decision(s: Scenario) -> int:
    """Branches an episode plays at each decision: one per plan of the library
    (``generation.branch_plans: library``), else ``generation.branches_per_decision``."""
    g = s.generation
    return len(s.plans) if g.branch_plans == "library" else g.branches_per_decision


def round_steps(seconds: float) -> int:
    return int(round(seconds / STEP_S))


def run_episode(scenario: Scenario, seed: int) -> list[Window]:
    """Windows of one episode (module docstring); deterministic in (scenario, seed). A scenario
    family's episode plays the scenario its seed draws (`epgsim.data.family.draw_scenario`)."""
    scenario = draw_scenario(scenario, seed)[0]
    g = scenario.generation
    rng = np.random.default_rng([seed, 0xE715])
    s = vary_traffic(scenario, rng) if g.vary_traffic else scenario
    backend = make_backend(s)
    scene_id = f"{scenario.name}/{seed}"
    period = round_steps(g.decision_period_s)
    n_steps = round_steps(scenario.duration_s)
    scenes: list[Scene] = []
    planned_step = np.zeros(n_steps + 1, bool)  # step k -> k+1 followed a drawn plan
    branch_windows: list[Window] = []
    try:
        scene = backend.reset(seed)
        if _forks(backend):
            backend.go_on_in_memory()  # the main line never reloads; branches fork
        scenes.append(scene)
        queue: list[EgoCommand] = []
        for k in range(n_steps):
            if k % period == 0:
                if k >= N_HISTORY - 1 and k + N_FUTURE <= n_steps:
                    if g.branch_plans == "library":
                        branch_windows += _library_windows(backend, scenes, s, scene_id)
                    else:
                        for _ in range(g.branches_per_decision):
                            branch_windows += _branch_window(backend, scenes, rng, s.road.lanes, scene_id)
                if rng.random() < g.planned_share:
                    queue = _capped(_draw_plan(rng, scene, s.road.lanes).commands(period))
                    planned_step[k:k + period] = True
                else:
                    queue = _natural(scene)[:period]
            scene = backend.step(queue[k % period] if k % period < len(queue) else queue[-1])
            scenes.append(scene)
    finally:
        backend.close()
    tracks = Tracks.from_scenes(scenes, STEP_S)
    windows = []
    for w in cut_windows(tracks, ego_ids=[int(tracks.ego_id)], stride=1, scene_id=scene_id, source=s.backend,
                         longitudinal_m=s.neighbourhood.longitudinal_m, adjacent_lanes=s.neighbourhood.adjacent_lanes):
        planned = planned_step[w.frame:w.frame + N_FUTURE].any()
        windows.append(replace(w, kind="planned" if planned else "natural"))
    windows += branch_windows
    windows += _other_windows(tracks, s, scene_id)
    return windows


def _forks(backend) -> bool:
    """Whether this backend's branches play in forked children (`Backend.forks_live`, where ``fork`` exists)."""
    return backend.forks_live and hasattr(os, "fork")


def play_branch(backend, commands: Sequence[EgoCommand]) -> list[Scene]:
    """The Scenes of ``commands`` played on a branch of ``backend``, which is left as it was.
    SUMO: in a forked child, which holds the live simulation bit for bit (the parent's
    `SumoBackend` must be the one loaded: `SumoBackend.go_on_in_memory`); elsewhere on
    ``backend.branch()`` (highway-env: a deep copy)."""
    if not _forks(backend):
        b = backend.branch()
        try:
            return [b.step(c) for c in commands]
        finally:
            b.close()
    return collect(*fork_call(lambda _w: [backend.step(c) for c in commands]))


def _branch_window(backend, scenes: list[Scene], rng, n_lanes: int, scene_id: str) -> list[Window]:
    """Play a drawn plan on a branch for 5 s: one planned window with the main line's history."""
    plan = _draw_plan(rng, scenes[-1], n_lanes)
    future = play_branch(backend, _capped(plan.commands(N_FUTURE)))
    tracks = Tracks.from_scenes(scenes[-N_HISTORY:] + future, STEP_S)
    ws = cut_windows(tracks, ego_ids=[int(tracks.ego_id)], stride=1, kind="planned",
                     scene_id=scene_id, source="branch")
    return ws[:1]


def _library_windows(backend, scenes: list[Scene], s: Scenario, scene_id: str) -> list[Window]:
    """One planned window per plan of the scenario's library, all with the main line's history:
    each plan realised from the ego's state with the perceived traffic and played on its own
    branch for 5 s, exactly as `epgsim.closedloop` plays its candidate plans."""
    from planners.base import LibraryPlanner

    plans = LibraryPlanner(s).propose(None, backend.ego_state, backend.road_geometry, backend.limits,
                                      traffic=perceived_traffic(scenes[-1]))
    out = []
    for p in plans:
        future = play_branch(backend, p.commands)
        tracks = Tracks.from_scenes(scenes[-N_HISTORY:] + future, STEP_S)
        out += cut_windows(tracks, ego_ids=[int(tracks.ego_id)], stride=1, kind="planned",
                           scene_id=scene_id, source="branch")[:1]
    return out


def _other_windows(tracks: Tracks, s: Scenario, scene_id: str) -> list[Window]:
    """Natural windows with other vehicles near the ego as egos."""
    g = s.generation
    if g.other_egos_radius_m <= 0:
        return []
    e = int(np.flatnonzero(tracks.ids == tracks.ego_id)[0])
    mid = tracks.n_frames // 2
    near = tracks.valid[mid] & (np.abs(tracks.xy[mid, :, 0] - tracks.xy[mid, e, 0]) <= g.other_egos_radius_m)
    near[e] = False
    ids = [int(i) for i in tracks.ids[near]]
    stride = max(1, round_steps(g.other_egos_stride_s))
    return cut_windows(tracks, ego_ids=ids, stride=stride, kind="natural", scene_id=scene_id, source=s.backend,
                       longitudinal_m=s.neighbourhood.longitudinal_m, adjacent_lanes=s.neighbourhood.adjacent_lanes)


def simulated_seconds(scenario: Scenario) -> float:
    """Simulated time of one episode after the warm-up: the main line plus its branches [s]."""
    g = scenario.generation
    period, n_steps = round_steps(g.decision_period_s), round_steps(scenario.duration_s)
    decisions = sum(1 for k in range(0, n_steps, period) if k >= N_HISTORY - 1 and k + N_FUTURE <= n_steps)
    return scenario.duration_s + decisions * branches_per_decision(scenario) * N_FUTURE * STEP_S


def bare_episode(scenario: Scenario, seed: int) -> None:
    """The simulator work of `run_episode` with nothing of epgsim's around it (benchmarks):
    the same warm-up, main-line steps and branches, stepped bare."""
    scenario = draw_scenario(scenario, seed)[0]
    g = scenario.generation
    rng = np.random.default_rng([seed, 0xE715])
    s = vary_traffic(scenario, rng) if g.vary_traffic else scenario
    backend = make_backend(s)
    period, n_steps = round_steps(g.decision_period_s), round_steps(scenario.duration_s)
    try:
        backend.reset(seed)
        forks = _forks(backend)
        if forks:
            backend.go_on_in_memory()
        for k in range(n_steps):
            if k % period == 0 and k >= N_HISTORY - 1 and k + N_FUTURE <= n_steps:
                for _ in range(branches_per_decision(s)):
                    if forks:  # as `play_branch` plays them
                        collect(*fork_call(lambda _w: [backend.bare_step() for _ in range(N_FUTURE)]))
                        continue
                    b = backend.branch()
                    for _ in range(N_FUTURE):
                        b.bare_step()
                    b.close()
            backend.bare_step()
    finally:
        backend.close()
