"""highway-env backend, the Scene: highway-env's vehicles in the world frame of `epgsim.core`
(`SceneMixin`, a part of `HighwayBackend`), and the collisions of a step.

highway-env's y grows to the RIGHT (`epgsim.sim.highway.road`, "Frames"): ``y_world = n_lanes * W
- y_hw``, ``heading_world = -heading_hw``, ``vy_world = -vy_hw``; the ego's pose is its exact
`EgoState`, not highway-env's copy of it. A Scene holds every vehicle of the moving window, by id.
A colliding pair is reported once per episode, in the step in which it first touches.
"""

from __future__ import annotations

import numpy as np

from epgsim.core import STEP_S, Scene


class SceneMixin:
    """The Scenes of `HighwayBackend` (module docstring)."""

    def _new_collisions(self, contacts: list[tuple[int, int]]) -> np.ndarray:
        if not contacts:
            return np.zeros((0, 2), np.int64)
        reported = self._st["reported"]
        new = set()
        for a, b in contacts:
            pair = (a, b) if a < b else (b, a)
            if pair not in reported:
                new.add(pair)
        reported.update(new)
        return np.array(sorted(new), np.int64).reshape(-1, 2)

    def _statics(self):
        st = self._st
        static = st["static"]
        if static is None:
            vehicles = st["road"].vehicles
            n = len(vehicles)
            ids = np.fromiter((v.vid for v in vehicles), np.int64, n)
            cat = np.fromiter((v.category for v in vehicles), np.int8, n)
            size = np.array([(v.LENGTH, v.WIDTH) for v in vehicles], dtype=float).reshape(n, 2)
            order = np.argsort(ids, kind="stable")
            if np.array_equal(order, np.arange(n)):
                order = None
            static = st["static"] = (ids, cat, size, order)
        return static

    def _extract(self, collisions: np.ndarray) -> Scene:
        st = self._st
        vehicles = st["road"].vehicles
        n = len(vehicles)
        ids, cat, size, order = self._statics()
        pos = np.array([v.position for v in vehicles], dtype=float).reshape(n, 2)
        heading = np.fromiter((v.heading for v in vehicles), float, n)
        speed = np.fromiter((v.speed for v in vehicles), float, n)
        c, s = np.cos(heading), np.sin(heading)
        xy = np.empty((n, 2))
        xy[:, 0] = pos[:, 0]
        xy[:, 1] = self._y_flip - pos[:, 1]
        vel = np.empty((n, 2))
        vel[:, 0] = speed * c
        vel[:, 1] = -speed * s
        heading = -heading
        k = 0 if vehicles and vehicles[0] is st["ego"] else vehicles.index(st["ego"])
        e = st["ego_state"]  # the ego's exact state
        xy[k] = (e.x_m, e.y_m)
        vel[k] = (e.speed_mps, e.lateral_speed_mps)
        heading[k] = e.heading_rad
        if order is not None:
            ids, cat, size = ids[order], cat[order], size[order]
            xy, vel, heading = xy[order], vel[order], heading[order]
        return Scene(t=round(st["step"] * STEP_S, 6), ids=ids, category=cat, xy=xy, velocity=vel, heading=heading,
                     size=size, lane=self.geometry.lane_of_y(xy[:, 1]), collisions=collisions)
