"""SUMO backend through libsumo.

libsumo runs ONE simulation per process, so a `SumoBackend` is a handle: the simulation it
describes is either the one loaded in libsumo ("active") or a saved state file. Stepping an
inactive handle saves the active one and reloads its own state. Exact branching (measured in
BACKEND-FACTS.md): an in-run ``loadState`` is not repeatable with random traffic, a full
``libsumo.load(args + ["--load-state", f])`` with ``--save-state.rng`` is, but a simulation
saved and reloaded in the middle of a run does not continue exactly as it would have (measured:
0.4 m after 2 s). So every handle's simulation is defined as "reload of its origin state, then
its own ego moves since": `branch()` saves the state, and the parent and the child both take it
as their origin; a handle that is switched out and back in is reloaded from its origin and its
logged ego moves are replayed (a few ms per step). Identical commands give identical futures
(max difference 0.0) however the handles' steps are interleaved.

The ego is epgsim's (`epgsim.sim.ego`): placed every SUMO step with ``moveToXY`` (keepRoute=2,
lateral position included), never by SUMO's driver model. Its collisions with other vehicles
are checked here geometrically as well as by SUMO.
"""

from __future__ import annotations

from itertools import chain
import math
import shutil
import uuid
import tempfile
from pathlib import Path

import libsumo
import numpy as np

from epgsim.scenario import Scenario
from epgsim.sim.base import STEP_S, Category, EgoCommand, KEEP, Scene
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, step_ego
from epgsim.sim.sumo_net import EGO_TYPE, SIM_STEP_S, TYPE_BY_ID, sumo_args, write_network, write_routes

SUBSTEPS = round(STEP_S / SIM_STEP_S)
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


class SumoError(RuntimeError):
    pass


class _DropAhead(float):
    """A log entry of `SumoBackend.drop_far_ahead`: the vehicles whose front bumper was beyond
    this x [m] were taken out (replayed on a reload like the ego's moves)."""


class _Process:
    """Which handle's simulation is loaded in this process's libsumo."""

    active: "SumoBackend | None" = None
    started: bool = False
    #: the handle whose `reset` loaded the simulation now loaded, until anything else loads
    fresh: "SumoBackend | None" = None


def ego_limits(s: Scenario) -> EgoLimits:
    return EgoLimits(accel_max_mps2=s.ego.comfort.accel_max_mps2, decel_max_mps2=s.ego.comfort.decel_max_mps2,
                     idm_desired_speed_mps=s.road.speed_limit_mps)


class SumoBackend:
    """`Backend` on SUMO. Construct with a validated `Scenario`."""

    name = "sumo"

    def __init__(self, scenario: Scenario, workdir: str | Path | None = None, collisions: str = "all"):
        """collisions: "all" -- SUMO's collision check reports every collision; "ego" -- only
        the ego's, by epgsim's own footprint check (SUMO's check off: faster, same motion)."""
        if collisions not in ("all", "ego"):
            raise ValueError(f"collisions must be 'all' or 'ego', got {collisions!r}")
        self.scenario = scenario
        self.collisions = collisions
        self.road = RoadGeometry(scenario.road.lanes, scenario.road.lane_width_m)
        self.limits = ego_limits(scenario)
        self._own_dir = workdir is None
        self.workdir = Path(tempfile.mkdtemp(prefix="epgsim-sumo-")) if workdir is None else Path(workdir)
        self.net = write_network(scenario, self.workdir)
        self._shared = {"refs": 1}  # workdir lifetime shared by branches
        self._origin: Path | None = None  # state file this handle's simulation restarts from
        #: since the origin: the ego's placement at each SUMO step (None: a bare step), and the
        #: `_DropAhead`s between them
        self._log: list[EgoState | _DropAhead | None] = []
        self._args: list[str] = []
        self._id_of: dict[str, int] = {}
        self._statics: dict[str, tuple[int, int, float, float]] = {}
        self._ego: EgoState | None = None
        self._scene: Scene | None = None
        self._t = 0.0
        self._closed = False
        #: None: a Scene holds every vehicle; else only those within this distance [m] of the
        #: ego along the road (faster: counterfactual branches need only the ego's surroundings)
        self.scene_radius_m: float | None = None
        self._static_cache: tuple | None = None  # (vehicle ids, their static arrays) of the last read
        #: (the Scene radius they were chosen for, the vehicles that may enter the Scene before
        #: the next full read) (`_after_step`); None after a (re)load or a bare step: read them all
        self._candidates: tuple[float, tuple[str, ...]] | None = None
        #: None: every vehicle stays until it leaves the road; else a vehicle whose front bumper
        #: is this far [m] behind the ego's centre at a step of the `PRUNE_EVERY` grid is taken out
        #: of the simulation (`epgsim run`: it can no longer reach the ego's surroundings, and SUMO's cost, reloads
        #: above all, grows with the vehicle count). Part of the simulated world: the main line
        #: and every branch apply it, so branching stays exact. Set before `reset`.
        self.prune_behind_m: float | None = None
        #: None: `drop_far_ahead` does nothing; else it takes out every vehicle whose front
        #: bumper is more than this far [m] ahead of the ego's centre (`epgsim run`: the tail of a
        #: counterfactual branch, which no selector continues from, `epgsim.loop.FAR_AHEAD_M`)
        self.far_ahead_m: float | None = None

    # -- lifecycle -----------------------------------------------------------------------
    def reset(self, seed: int) -> Scene:
        routes, ids = write_routes(self.scenario, self.workdir, seed)
        self._args = sumo_args(self.scenario, self.net, routes, seed, collisions=self.collisions == "all")
        if _Process.started:
            libsumo.load(self._args[1:])
        else:
            libsumo.start(self._args)
            _Process.started = True
        _Process.active = self
        self._candidates = None
        self._id_of, self._statics = {EGO: 0, **ids}, {}
        warm = round(self.scenario.traffic.warmup_s / SIM_STEP_S)
        for _ in range(warm):
            libsumo.simulationStep()
        self._insert_ego()
        self._origin, self._log = self._save_state(), []
        _Process.active = None  # restart from the origin too, as every branch will
        _Process.fresh = self  # what is loaded is this handle's warm-up (`go_on_in_memory`)
        self._t = 0.0
        self._scene = self._read_scene(np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
        return self._scene

    def go_on_in_memory(self) -> None:
        """Right after `reset`: go on from the simulation loaded now instead of restarting from
        the origin state file. A world that never reloads (forked branches, `epgsim.nodes`,
        `epgsim.data.episodes`) keeps the other vehicles' lane changes under way, which a
        reload restarts (SUMO saves no lane-change progress)."""
        if _Process.fresh is not self or _Process.active is not None or self._log or self._closed:
            raise SumoError("go_on_in_memory: only right after reset")
        _Process.active = self

    def _insert_ego(self) -> None:
        """Add the ego at ``ego.start_x_m`` in its lane. Vehicles of that lane closer to its place
        than the gap a spawned vehicle keeps are removed first, as `epgsim.sim.highway` does:
        the larger of the ego's (IDM s0 + v0 T / 2) and the vehicle's own (minGap + v tau / 2),
        measured where the vehicle will be when the ego appears (after the one step that places
        it: a follower at 17 m/s closes 3.4 m in it; session 12 found one left 0.28 m behind).
        Its speed, unless ``ego.speed_mps`` is set, is the mean of that lane's vehicles within
        60 m, those removed included (before session 12: excluded)."""
        s = self.scenario
        x0 = s.ego_start_x_m
        y0 = self.road.lane_center_y(s.ego.lane)
        L = s.ego.length_m
        b = s.traffic.behaviour
        in_lane = []  # (id, centre x after the insertion step [m], length [m], speed [m/s])
        for vid in libsumo.vehicle.getIDList():
            fx, fy = libsumo.vehicle.getPosition(vid)
            if abs(fy - y0) < self.road.lane_width_m / 2:
                length, v = libsumo.vehicle.getLength(vid), libsumo.vehicle.getSpeed(vid)
                in_lane.append((vid, fx - length / 2.0 + v * SIM_STEP_S, length, v))
        speeds = [v for _, cx, _, v in in_lane if abs(cx - x0) < 60.0]
        v0 = s.ego.speed_mps if s.ego.speed_mps is not None else (float(np.mean(speeds)) if speeds else 0.6 * s.road.speed_limit_mps)
        ego_req = self.limits.idm_min_gap_m + v0 * self.limits.idm_time_headway_s / 2.0
        for vid, cx, length, v in in_lane:
            gap = abs(cx - x0) - (length + L) / 2.0
            if gap < max(ego_req, b.min_gap_m + v * b.time_headway_s / 2.0):
                libsumo.vehicle.remove(vid)  # make room
        libsumo.vehicle.add(EGO, "r_main", typeID=EGO_TYPE, depart="now", departSpeed=str(min(v0, 45.0)))
        self._ego = EgoState(x_m=x0, y_m=y0, speed_mps=v0, lane=s.ego.lane, length_m=L, width_m=s.ego.width_m)
        self._apply_ego_settings()
        self._place_ego(self._ego)
        libsumo.simulationStep()
        self._after_step(self._ego)

    def _apply_ego_settings(self) -> None:
        # TraCI settings are not in SUMO's state files: set again after every (re)load.
        libsumo.vehicle.setLaneChangeMode(EGO, 0)
        libsumo.vehicle.setSpeedMode(EGO, 0)

    def _place_ego(self, e: EgoState) -> None:
        h = e.heading_rad
        fx = e.x_m + e.length_m / 2.0 * math.cos(h)
        fy = e.y_m + e.length_m / 2.0 * math.sin(h)
        libsumo.vehicle.moveToXY(EGO, "", -1, fx, fy, 90.0 - math.degrees(h), 2)
        libsumo.vehicle.setSpeed(EGO, e.speed_mps)

    def activate(self) -> None:
        """Make this handle's simulation the one loaded in libsumo: reload its origin and
        replay its logged ego moves (nothing to do when it is loaded already)."""
        if self._closed:
            raise SumoError("this SUMO backend was closed")
        if _Process.active is self:
            return
        _Process.fresh = None
        if self._origin is None:
            raise SumoError("reset() first")
        if _Process.started:
            libsumo.load(self._args[1:] + ["--load-state", str(self._origin)])
        else:  # a fresh process (a branch worker, `epgsim.branches`)
            libsumo.start(self._args + ["--load-state", str(self._origin)])
            _Process.started = True
        self._candidates = None
        self._apply_ego_settings()
        for e in self._log:
            if isinstance(e, _DropAhead):
                self._drop_beyond(e)
                continue
            if e is not None:  # None: a bare step (benchmarks), the ego not placed
                self._place_ego(e)
            libsumo.simulationStep()
            self._after_step(e)
        _Process.active = self

    def _after_step(self, ego: EgoState | None) -> tuple[tuple[str, ...], np.ndarray] | None:
        """After every SUMO step: on the prune grid, take out the vehicles `prune_behind_m`
        behind the ego; return the vehicles a Scene may need and their front-bumper positions
        (n, 2) [m], or None (read them all).

        With ``scene_radius_m`` set, every vehicle's position is read only on the grid (every
        `PRUNE_EVERY` steps, or after a reload, a teleport); in between only those of the
        "candidates": the vehicles then within the Scene's span widened by `CANDIDATE_MARGIN_M`,
        and those departed since. No vehicle can cross the margin in between, so the Scene is
        the one a full read gives (tested)."""
        if ego is None or (self.prune_behind_m is None and self.scene_radius_m is None):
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
        if self.prune_behind_m is not None and step % PRUNE_EVERY == 0:
            behind = front[:, 0] < ego.x_m - self.prune_behind_m  # never the ego: its front is ahead
            if behind.any():
                for i in np.flatnonzero(behind):
                    libsumo.vehicle.remove(ids[i])
                ids = tuple(v for v, b in zip(ids, behind) if not b)
                front = front[~behind]
        self._candidates = None
        if self.scene_radius_m is not None:
            lo, hi = self._scene_span(ego)
            near = (front[:, 0] >= lo - CANDIDATE_MARGIN_M) & (front[:, 0] <= hi + CANDIDATE_MARGIN_M)
            self._candidates = (self.scene_radius_m, tuple(v for v, k in zip(ids, near) if k))
        return ids, front

    def _scene_span(self, ego: EgoState) -> tuple[float, float]:
        """The span along the road [m] of the front bumpers of the vehicles a Scene holds."""
        return ego.x_m - self.scene_radius_m, ego.x_m + self.scene_radius_m + 20.0

    def _save_state(self) -> Path:
        # unique across the branch worker processes (`epgsim.branches`), whose pids may repeat
        path = self.workdir / f"state-{uuid.uuid4().hex}.xml"
        libsumo.simulation.saveState(str(path))
        return path

    # -- stepping ------------------------------------------------------------------------
    def step(self, command: EgoCommand = KEEP) -> Scene:
        self.activate()
        states = step_ego(self._ego, command, self.limits, self.road, self._scene, SUBSTEPS)
        collisions: set[tuple[int, int]] = set()
        teleports: list[int] = []
        for e in states:
            self._place_ego(e)
            libsumo.simulationStep()
            present = self._after_step(e)
            self._log.append(e)
            for c in libsumo.simulation.getCollisions():
                a, b = self._int_id(c.collider), self._int_id(c.victim)
                collisions.add((min(a, b), max(a, b)))
            teleports.extend(self._int_id(v) for v in libsumo.simulation.getStartingTeleportIDList())
        self._ego = states[-1]
        self._t += STEP_S
        scene = self._read_scene(np.array(sorted(collisions), np.int64).reshape(-1, 2),
                                 np.array(sorted(set(teleports)), np.int64), present)
        self._scene = scene
        return scene

    def bare_step(self) -> None:
        """The bare simulator loop for benchmarks: SUMO steps, nothing of epgsim (the ego is not
        placed: SUMO drives it at its last speed). Logged as a bare step, so a restore replays it."""
        self.activate()
        self._candidates = None  # departures and arrivals of these steps go unseen
        for _ in range(SUBSTEPS):
            libsumo.simulationStep()
            self._log.append(None)

    def drop_far_ahead(self, from_x_m: float) -> int:
        """Take out every vehicle whose front bumper is more than `far_ahead_m` ahead of
        ``from_x_m`` (nothing when it is None); how many. A change of this simulation's world
        from now on, logged, so that a reload replays it."""
        if self.far_ahead_m is None:
            return 0
        self.activate()
        mark = _DropAhead(from_x_m + self.far_ahead_m)
        self._log.append(mark)
        return self._drop_beyond(mark)

    def _drop_beyond(self, x_m: float) -> int:
        ids = libsumo.vehicle.getIDList()
        front = np.fromiter(chain.from_iterable(map(_get_position, ids)), float, 2 * len(ids)).reshape(-1, 2)
        far = np.flatnonzero(front[:, 0] > x_m)
        for i in far:
            if ids[i] != EGO:
                libsumo.vehicle.remove(ids[i])
        self._candidates = None  # the next step reads them all
        return int(far.size)

    def _int_id(self, sumo_id: str) -> int:
        i = self._id_of.get(sumo_id)
        if i is None:
            raise SumoError(f"vehicle {sumo_id!r} is not one epgsim inserted")
        return i

    def _read_scene(self, collisions: np.ndarray, teleports: np.ndarray,
                    present: tuple[tuple[str, ...], np.ndarray] | None = None) -> Scene:
        """The Scene of the loaded simulation; ``present``: the vehicle ids and front positions
        `_after_step` has just read (a superset of the Scene's when ``scene_radius_m`` is set)."""
        V = libsumo.vehicle
        front = None
        if present is not None:
            ids, front = present
        else:
            ids = V.getIDList()
        if self.scene_radius_m is not None:  # only the vehicles near the ego (front bumpers)
            lo, hi = self._scene_span(self._ego)
            if front is None:
                ids = tuple(v for v in ids if lo <= _get_position(v)[0] <= hi)
            else:
                near = (front[:, 0] >= lo) & (front[:, 0] <= hi)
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
            if cls is None:
                raise SumoError(f"unknown vehicle type {type_id!r} of {vid!r}")
            cat = cls.category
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

    # -- branching -----------------------------------------------------------------------
    def branch(self) -> "SumoBackend":
        if self._origin is not None and not self._log:
            origin = self._origin  # nothing played since the origin: share it, no save or reload
        else:
            self.activate()
            origin = self._save_state()
        child = self._sibling(origin)
        self._origin, self._log = origin, []
        if _Process.active is self:
            _Process.active = None  # both restart from the origin: identical futures
        return child

    def reseeded(self, seed: int) -> "SumoBackend":
        """A branch of the present state whose simulation reloads it under another RNG seed:
        the same vehicles, positions and speeds, other driver noise from now on (SUMO restores
        a saved generator by replaying its draw count from ``--seed``). Not an exact branch, on
        purpose: it measures how far the traffic's own randomness alone moves the futures
        (`epgsim bench noise`)."""
        child = self.branch()
        args = list(child._args)
        args[args.index("--seed") + 1] = str(int(seed))
        child._args = args
        return child

    def rebase(self) -> None:
        """Make the present state this handle's origin (saved now), so that switching it in
        later reloads it without replaying any moves. The state it describes is unchanged, but
        going on from a reload is not bit for bit going on in memory (measured: 8e-4 m apart
        after 3 s of keep), so a world must reload at the same points on every path."""
        if self._origin is not None and not self._log:
            return
        self.activate()
        self._origin, self._log = self._save_state(), []
        _Process.active = None  # from now on it is "its origin, reloaded", like every handle

    def snapshot(self) -> "SumoBackend":
        """A new handle whose origin is the present state, saved now; unlike `branch`, this
        handle goes on undisturbed (a saveState changes nothing in the running simulation:
        measured, and the file equals the one a separate replay to the same step would save,
        timestamp aside). How a branch that plays the chosen plan also gives the next state of
        the closed loop's main line."""
        self.activate()
        return self._sibling(self._save_state())

    def _sibling(self, origin: Path) -> "SumoBackend":
        """A new handle of this world and work directory whose simulation is ``origin``."""
        h = object.__new__(SumoBackend)
        h.__dict__.update(self.__dict__)
        h._statics = dict(self._statics)
        h._origin, h._log = origin, []
        self._shared["refs"] += 1
        return h

    def adopt(self, other: "SumoBackend") -> None:
        """Take over the simulation of ``other``, a copy of this handle that a worker process
        played and rebased, or a snapshot of one of its branches (`epgsim.branches`); this
        handle keeps its own lifetime bookkeeping and what it reads (``scene_radius_m``)."""
        if self._closed:
            raise SumoError("this SUMO backend was closed")
        if (other.prune_behind_m, other.far_ahead_m, other.workdir) != (self.prune_behind_m, self.far_ahead_m,
                                                                          self.workdir):
            raise SumoError("adopt: not a simulation of this handle's world")
        keep = {k: self.__dict__[k] for k in ("_shared", "_own_dir", "_closed", "scene_radius_m")}
        self.__dict__.update(other.__dict__)
        self.__dict__.update(keep)
        if _Process.active is self:
            _Process.active = None

    def discard(self) -> None:
        """Close a snapshot nobody adopted, and delete its state file (it is its own)."""
        origin = self._origin
        self.close()
        if origin is not None:
            origin.unlink(missing_ok=True)

    # -- pickling (a handle sent to a branch worker process) ---------------------------------
    def __getstate__(self) -> dict:
        if self._closed:
            raise SumoError("a closed handle cannot be sent to another process")
        if self._log:  # (a handle never reset has no origin: a worker may reset it)
            raise SumoError("only a handle at its origin (a fresh branch) can be sent to another process")
        state = dict(self.__dict__)
        state["_shared"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        # the copy in another process never owns the work directory (its parent does)
        self._shared, self._own_dir = {"refs": 1}, False

    @property
    def origin_file(self) -> Path | None:
        """The state file this handle's simulation is, when nothing was played since (a fresh
        branch); None otherwise. Handles with the same one are the same simulation."""
        return self._origin if not self._log and not self._closed else None

    @property
    def ego_state(self) -> EgoState:
        """The ego's exact kinematic state (what plans are realised from)."""
        return self._ego

    @property
    def road_geometry(self) -> RoadGeometry:
        return self.road

    @property
    def vehicle_count(self) -> int:
        return len(self._scene) if self._scene is not None else 0

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if _Process.active is self:
            _Process.active = None
        self._shared["refs"] -= 1
        if self._shared["refs"] == 0 and self._own_dir:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> "SumoBackend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
