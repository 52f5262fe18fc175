"""`epgsim simulate`: the ego keeps its lane and speed; every vehicle's track is recorded."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from tqdm import tqdm

from epgsim.data.tracks import Tracks
from epgsim.scenario import Scenario
from epgsim.sim import STEP_S, EgoCommand, Scene, make_backend

#: "The ego's surroundings" in reports: vehicles within this distance along the road [m].
SURROUNDINGS_M = 150.0


@dataclass(frozen=True)
class SimulationResult:
    tracks: Tracks
    class_counts: dict[str, int]  # distinct vehicles per category name
    collisions: int  # colliding pairs, summed over steps
    teleports: int
    surroundings_median: float  # vehicles within +/-SURROUNDINGS_M of the ego, median over steps


def run_keep(scenario: Scenario, seconds: float, seed: int, progress: bool = True) -> SimulationResult:
    backend = make_backend(scenario)
    try:
        scene = backend.reset(seed)
        keep = EgoCommand(target_speed=float(scene.speed[scene.ego_index]), follow_leader=True)
        scenes: list[Scene] = [scene]
        steps = round(seconds / STEP_S)
        for _ in tqdm(range(steps), desc="simulate", unit="step", disable=not progress, leave=False):
            scenes.append(backend.step(keep))
    finally:
        backend.close()
    tracks = Tracks.from_scenes(scenes, STEP_S)
    from epgsim.sim.base import CATEGORY_NAMES

    counts = Counter(CATEGORY_NAMES[c] for c in tracks.category.tolist())
    near = []
    for s in scenes:
        ex = s.xy[s.ego_index, 0]
        near.append(int(((abs(s.xy[:, 0] - ex)) <= SURROUNDINGS_M).sum()) - 1)
    near.sort()
    return SimulationResult(
        tracks=tracks,
        class_counts={n: counts.get(n, 0) for n in CATEGORY_NAMES},
        collisions=tracks.collisions,
        teleports=tracks.teleports,
        surroundings_median=float(near[len(near) // 2]),
    )
