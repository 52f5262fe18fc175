"""Helpers shared by the backend tests (SUMO and highway-env are checked the same way)."""

import numpy as np

#: a small SUMO on-ramp world (3 lanes, 1.2 km) as a scenario mapping: the SUMO backend tests
#: (`parse_scenario(TINY_ONRAMP)`) and the benchmark tests (written to a YAML file)
TINY_ONRAMP = {
    "name": "tiny", "backend": "sumo", "duration_s": 20,
    "road": {"type": "onramp", "lanes": 3, "length_m": 1200,
             "ramp": {"merge_x_m": 250, "accel_lane_length_m": 120, "demand_vph": 500},
             "bottleneck": {"start_x_m": 1000, "length_m": 150, "speed_limit_mps": 9.0}},
    "traffic": {"demand_vph_per_lane": [1900, 2000, 2100], "warmup_s": 70,
                "mix": {"car": 0.7, "truck": 0.2, "motorcycle": 0.1}},
    "ego": {"lane": 1, "start_x_m": 500},
}


def play(backend, commands):
    """The scenes after each command."""
    return [backend.step(c) for c in commands]


def max_diff(a, b):
    """Largest difference of positions and velocities between two runs of scenes [m, m/s];
    the vehicles must be the same, frame by frame."""
    assert len(a) == len(b)
    d = 0.0
    for sa, sb in zip(a, b):
        assert np.array_equal(sa.ids, sb.ids)
        d = max(d, float(np.abs(sa.xy - sb.xy).max()), float(np.abs(sa.velocity - sb.velocity).max()))
    return d


def follower_of_ego(scene):
    """Id of the nearest vehicle behind the ego in its lane."""
    e = scene.ego_index
    same = (scene.lane == scene.lane[e]) & (scene.xy[:, 0] < scene.xy[e, 0]) & (scene.ids != 0)
    assert same.any(), "no follower behind the ego"
    return int(scene.ids[same][np.argmax(scene.xy[same, 0])])


#: a small SUMO straight road (2 lanes, 600 m) for the tests of what the closed loop hands on
WIRING = {"name": "wiring", "backend": "sumo", "seed": 2, "duration_s": 9,
          "road": {"type": "straight", "lanes": 2, "length_m": 600},
          "traffic": {"demand_vph_per_lane": [1500, 1500], "warmup_s": 20},
          "ego": {"lane": 1, "start_x_m": 200}}


def predicted_safety_arguments(monkeypatch, scenarios, position: int, keyword: str) -> list:
    """One counterfactual step (a constant-velocity predictor, after 3 s of `keep`) on each
    scenario; the argument of `epgsim.closedloop.predicted_safety` at ``position`` (or ``keyword``)
    that each step handed it."""
    from epgsim.closedloop import step as loop
    from epgsim.predict.base import ConstantVelocityPredictor
    from planners.base import load_planner

    seen = []
    real = loop.predicted_safety

    def spy(*args, **kwargs):
        seen.append(args[position] if len(args) > position else kwargs.get(keyword))
        return real(*args, **kwargs)

    monkeypatch.setattr(loop, "predicted_safety", spy)
    for sc in scenarios:
        backend = loop.run_backend(sc)
        try:
            scenes = [backend.reset(2)]
            for _ in range(15):
                scenes.append(backend.step())
            loop.counterfactual_step(backend, scenes, sc, load_planner(None, sc), "library",
                                     {"cv": ConstantVelocityPredictor().predict})
        finally:
            backend.close()
    return seen
