"""SUMO backend, reading: what `SumoBackend` reads from libsumo after every SUMO step (the
pruning grid, the candidate vehicles of the next Scene) and the Scene itself (`ReadingMixin`).

Vehicles far behind the ego are pruned, and every vehicle's position is read, on a grid of
`PRUNE_EVERY` SUMO steps; in between, with a finite ``scene_radius_m``, only the candidates'
positions are read: the vehicles within the Scene's span widened by `CANDIDATE_MARGIN_M`, and
those departed since (docs/backends.md, "SUMO: pruning, candidate reads and narrowed tails").
SUMO reports the front bumper; a Scene holds the footprint's centre (`epgsim.core`), the ego's
exact `EgoState`, and the ego's collisions by epgsim's own footprint check as well as SUMO's.
"""

from __future__ import annotations

import math
import zlib
from itertools import chain

import libsumo
import numpy as np

from epgsim.core import Category, Scene
from epgsim.sim.ego import EgoState
from epgsim.sim.sumo.network import EGO_TYPE, SIM_STEP_S, TYPE_BY_ID

#: vehicles behind the ego are pruned (`SumoBackend.prune_behind_m`), and every vehicle's
#: position is read, on a grid of this many SUMO steps (1 s) of simulation time: the same
#: steps on every path through the branch tree, so branching stays exact
PRUNE_EVERY = 5
#: between two full reads (at most 4 steps, 0.8 s) no vehicle moves this far [m] relative to
#: the ego (125 m/s of relative speed; no vehicle type is faster than 45 m/s, and the ego's
#: desired speed is the limit, at most 45 m/s), so the vehicles that can enter a Scene meanwhile
#: are those within its span widened by it, and the ones departed since
CANDIDATE_MARGIN_M = 100.0
_get_position = libsumo._libsumo.vehicle_getPosition
_get_angle = libsumo._libsumo.vehicle_getAngle
_get_speed = libsumo._libsumo.vehicle_getSpeed
EGO = "ego"
#: the category of a user's vehicle type, by its SUMO vehicle class (others: cars)
VCLASS_CATEGORY = {"truck": Category.TRUCK, "trailer": Category.TRUCK, "bus": Category.TRUCK,
                   "coach": Category.TRUCK, "delivery": Category.TRUCK, "motorcycle": Category.MOTORCYCLE,
                   "moped": Category.MOTORCYCLE}


class SumoError(RuntimeError):
    pass


class ReadingMixin:
    """The reading half of `SumoBackend` (module docstring)."""

    def _radius_limited(self) -> bool:
        """Whether a Scene holds only the vehicles near the ego (``scene_radius_m`` finite)."""
        r = self.scene_radius_m
        return r is not None and r != math.inf

    def _after_step(self, ego: EgoState | None) -> tuple[tuple[str, ...], np.ndarray] | None:
        """After every SUMO step: on the prune grid, take out the vehicles `prune_behind_m`
        behind the ego; return the vehicles a Scene may need and their front-bumper positions
        (n, 2) [m], or None (read them all).

        With a finite ``scene_radius_m``, every vehicle's position is read only on the grid (every
        `PRUNE_EVERY` steps, or after a reload, a teleport); in between only those of the
        "candidates": the vehicles then within the Scene's span widened by `CANDIDATE_MARGIN_M`,
        and those departed since. No vehicle can cross the margin in between, so the Scene is
        the one a full read gives (tested)."""
        if ego is None or (self.prune_behind_m is None and not self._radius_limited()):
            self._candidates = None  # a bare step (or nothing to track): they go unseen
            return None
        step = round(libsumo.simulation.getTime() / SIM_STEP_S)
        cands = None
        if self._candidates is not None and self._candidates[0] == self.scene_radius_m:
            cands = self._candidates[1]  # built for this Scene radius
        if cands is not None and step % PRUNE_EVERY:
            sim = libsumo.simulation
            if sim.getStartingTeleportIDList() or sim.getEndingTeleportIDList():
                cands = None  # a teleport can put a vehicle anywhere: read them all
            else:
                gone, new = sim.getArrivedIDList(), sim.getDepartedIDList()
                if gone or new:
                    gone = set(gone)
                    cands = tuple(v for v in cands if v not in gone) + tuple(v for v in new if v not in gone)
                    self._candidates = (self.scene_radius_m, cands)
            if cands is not None:
                front = np.fromiter(chain.from_iterable(map(_get_position, cands)), float, 2 * len(cands)).reshape(-1, 2)
                return cands, front
        ids = libsumo.vehicle.getIDList()
        front = np.fromiter(chain.from_iterable(map(_get_position, ids)), float, 2 * len(ids)).reshape(-1, 2)
        along = self._world(front)[:, 0]  # world x of the front bumpers
        if self.prune_behind_m is not None and step % PRUNE_EVERY == 0:
            behind = along < ego.x_m - self.prune_behind_m  # never the ego: its front is ahead
            if behind.any():
                for i in np.flatnonzero(behind):
                    libsumo.vehicle.remove(ids[i])
                ids = tuple(v for v, b in zip(ids, behind) if not b)
                front, along = front[~behind], along[~behind]
        self._candidates = None
        if self._radius_limited():
            lo, hi = self._scene_span(ego)
            near = (along >= lo - CANDIDATE_MARGIN_M) & (along <= hi + CANDIDATE_MARGIN_M)
            self._candidates = (self.scene_radius_m, tuple(v for v, k in zip(ids, near) if k))
        return ids, front

    def _scene_span(self, ego: EgoState) -> tuple[float, float]:
        """The span along the road [m] of the front bumpers of the vehicles a Scene holds."""
        return ego.x_m - self.scene_radius_m, ego.x_m + self.scene_radius_m + 20.0
    def _int_id(self, sumo_id: str) -> int:
        i = self._id_of.get(sumo_id)
        if i is None:
            if self.frame is None:
                raise SumoError(f"vehicle {sumo_id!r} is not one epgsim inserted")
            # a user's flow or trip: an id from its name alone, the same in every branch and process
            i = self._id_of[sumo_id] = (1 << 32) + zlib.crc32(sumo_id.encode())
        return i

    def _read_scene(self, collisions: np.ndarray, teleports: np.ndarray,
                    present: tuple[tuple[str, ...], np.ndarray] | None = None) -> Scene:
        """The Scene of the loaded simulation; ``present``: the vehicle ids and front positions
        `_after_step` has just read (a superset of the Scene's when ``scene_radius_m`` is finite)."""
        V = libsumo.vehicle
        front = None
        if present is not None:
            ids, front = present
        else:
            ids = V.getIDList()
        if self._radius_limited():  # only the vehicles near the ego (front bumpers)
            lo, hi = self._scene_span(self._ego)
            if front is None:
                front = np.fromiter(chain.from_iterable(map(_get_position, ids)), float, 2 * len(ids)).reshape(-1, 2)
            along = self._world(front)[:, 0]
            near = (along >= lo) & (along <= hi)
            ids, front = tuple(v for v, k in zip(ids, near) if k), front[near]
        n = len(ids)
        cached = self._static_cache
        if cached is not None and cached[0] == ids:
            _, out_id, cat, size, order, ego_k = cached
        else:  # the set of vehicles changed: rebuild their static arrays
            statics = self._statics
            for vid in ids:
                if vid not in statics:
                    statics[vid] = self._static(vid)
            st = np.fromiter(chain.from_iterable(map(statics.__getitem__, ids)), float, 4 * n).reshape(n, 4)
            out_id, cat, size = st[:, 0].astype(np.int64), st[:, 1].astype(np.int8), st[:, 2:4].copy()
            order, ego_k = np.argsort(out_id, kind="stable"), np.flatnonzero(out_id == 0)
            self._static_cache = (ids, out_id, cat, size, order, ego_k)
        # the raw SWIG getters (libsumo's Python wrappers add ~40%), flat iterators converted once
        if front is None:
            front = np.fromiter(chain.from_iterable(map(_get_position, ids)), float, 2 * n).reshape(n, 2)
        angle = np.fromiter(map(_get_angle, ids), float, n)
        speed = np.fromiter(map(_get_speed, ids), float, n)
        heading = np.radians(90.0 - angle)
        if self.frame is not None:  # a user's network: into the world frame along its route
            front, heading = self.frame.to_world_pose(front, heading)
        c, s = np.cos(heading), np.sin(heading)
        xy = front - 0.5 * size[:, :1] * np.stack([c, s], axis=1)
        vel = speed[:, None] * np.stack([c, s], axis=1)
        if ego_k.size:  # the ego's exact state (SUMO rounds the angle of moved vehicles)
            k, e = int(ego_k[0]), self._ego
            xy[k] = (e.x_m, e.y_m)
            vel[k] = (e.speed_mps, e.lateral_speed_mps)
            heading[k] = e.heading_rad
            collisions = self._ego_overlaps(out_id, xy, size, k, collisions)
        return Scene(
            t=round(self._t, 6), ids=out_id[order], category=cat[order], xy=xy[order], velocity=vel[order],
            heading=heading[order], size=size[order], lane=self.road.lane_of_y(xy[order, 1]),
            collisions=collisions, teleports=teleports,
        )

    def _static(self, vid: str) -> tuple[int, int, float, float]:
        type_id = libsumo.vehicle.getTypeID(vid)
        if type_id == EGO_TYPE:
            cat = Category.CAR
        else:
            cls = TYPE_BY_ID.get(type_id.split("@")[0])
            if cls is not None:
                cat = cls.category
            elif self.frame is not None:  # a user's vehicle type: its category by its class
                cat = VCLASS_CATEGORY.get(libsumo.vehicle.getVehicleClass(vid), Category.CAR)
            else:
                raise SumoError(f"unknown vehicle type {type_id!r} of {vid!r}")
        return (self._int_id(vid), int(cat), libsumo.vehicle.getLength(vid), libsumo.vehicle.getWidth(vid))

    @staticmethod
    def _ego_overlaps(ids: np.ndarray, xy: np.ndarray, size: np.ndarray, k: int, collisions: np.ndarray) -> np.ndarray:
        """Add ego-vs-others footprint overlaps (rectangles in the road frame: headings are small)."""
        dx = np.abs(xy[:, 0] - xy[k, 0])
        dy = np.abs(xy[:, 1] - xy[k, 1])
        hit = (dx < (size[:, 0] + size[k, 0]) / 2.0) & (dy < (size[:, 1] + size[k, 1]) / 2.0)
        hit[k] = False
        if not hit.any():
            return collisions
        pairs = {tuple(p) for p in collisions.tolist()}
        pairs |= {(min(int(ids[k]), int(o)), max(int(ids[k]), int(o))) for o in ids[hit]}
        return np.array(sorted(pairs), np.int64).reshape(-1, 2)

