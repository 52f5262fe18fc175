"""Helpers shared by the backend tests (SUMO and highway-env are checked the same way)."""

import numpy as np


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
