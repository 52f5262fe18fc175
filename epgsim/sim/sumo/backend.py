"""SUMO backend, `SumoBackend`: handles of simulations in this process's libsumo, their
lifecycle (reset, the ego's insertion, stepping), exact branching by saved states, worker
processes and the `epgsim.sim.base.Backend` abilities of the closed loop.

libsumo runs ONE simulation per process, so a `SumoBackend` is a handle: the simulation it
describes is either the one loaded in libsumo ("active") or a saved state file. Stepping an
inactive handle saves the active one and reloads its own state. Exact branching
(docs/backends.md, "SUMO: exact branching by state reload"): an in-run ``loadState`` is not
repeatable with random traffic, a full ``libsumo.load(args + ["--load-state", f])`` with
``--save-state.rng`` is, but a simulation saved and reloaded in the middle of a run does not
continue exactly as it would have (measured: 0.4 m after 2 s). So every handle's simulation is
defined as "reload of its origin state, then its own ego moves since": `branch()` saves the
state, and the parent and the child both take it as their origin; a handle that is switched out
and back in is reloaded from its origin and its logged ego moves are replayed (a few ms per
step). Identical commands give identical futures (max difference 0.0) however the handles'
steps are interleaved.

The ego is epgsim's (`epgsim.sim.ego`): placed every SUMO step with ``moveToXY`` (keepRoute=2,
lateral position included), never by SUMO's driver model. What is read after each step, and the
Scene, are `epgsim.sim.sumo.reading`'s.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import uuid
from itertools import chain
from pathlib import Path

import libsumo
import numpy as np

from epgsim.core import KEEP, STEP_S, EgoCommand, Scene
from epgsim.scenario import Scenario
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, step_ego
from epgsim.sim.sumo.network import EGO_TYPE, SIM_STEP_S, sumo_args, write_network, write_routes, write_user_files
from epgsim.sim.sumo.reading import EGO, ReadingMixin, SumoError, _get_position

SUBSTEPS = round(STEP_S / SIM_STEP_S)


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


class SumoBackend(ReadingMixin):
    """`Backend` on SUMO. Construct with a validated `Scenario`."""

    name = "sumo"
    #: libsumo holds one simulation per process: a forked child holds the live one, bit for bit
    forks_live = True

    @staticmethod
    def warmup_seconds(scenario: Scenario) -> float:
        """The scenario's ``traffic.warmup_s`` in full."""
        return scenario.traffic.warmup_s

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
        #: the world frame of a user's network (`epgsim.curvilinear`); None: a generated road,
        #: whose SUMO coordinates are the world frame
        self.frame = None
        if scenario.road.type == "sumo_net":
            from epgsim.sumo_files import summarise_network

            self.frame = summarise_network(scenario.road.net_file, scenario.road.route).frame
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
        #: math.inf: a Scene holds every vehicle; else only those whose front bumper is within
        #: this distance [m] of the ego's centre along the road (20 m more ahead: every vehicle
        #: whose centre is within it) (faster: counterfactual branches need only the ego's
        #: surroundings). Read-side only: it changes no motion, and may change at any time.
        self.scene_radius_m: float = math.inf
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
        #: counterfactual branch, which no selector continues from, `epgsim.closedloop.FAR_AHEAD_M`)
        self.far_ahead_m: float | None = None

    def configure_closed_loop(self, prune_behind_m: float, far_ahead_m: float, scene_radius_m: float) -> None:
        """`Backend.configure_closed_loop`: sets `prune_behind_m`, `far_ahead_m` (math.inf: None,
        nothing taken out) and `scene_radius_m`. Pruning is part of the simulated world: after
        `reset` it can only be set again to what it is (a branch of the world, say)."""
        prune = None if prune_behind_m == math.inf else float(prune_behind_m)
        if self._origin is not None and prune != self.prune_behind_m:
            raise SumoError(f"configure_closed_loop: prune_behind_m is part of the simulated world ({self.prune_behind_m}"
                            f" m here), set before reset; got {prune_behind_m}")
        self.prune_behind_m = prune
        self.far_ahead_m = None if far_ahead_m == math.inf else float(far_ahead_m)
        self.scene_radius_m = float(scene_radius_m)

    # -- lifecycle -----------------------------------------------------------------------
    def reset(self, seed: int) -> Scene:
        routes, ids = write_routes(self.scenario, self.workdir, seed)
        files, adds, file_ids = write_user_files(self.scenario, self.workdir)
        ids.update({v: len(ids) + 1 + k for k, v in enumerate(file_ids) if v not in ids})
        self._args = sumo_args(self.scenario, self.net, [routes] + ([files] if files else []), seed,
                               collisions=self.collisions == "all", additional=adds)
        if _Process.started:
            libsumo.load(self._args[1:])
        else:
            libsumo.start(self._args)
            _Process.started = True
        _Process.active = self
        self._candidates = None
        self._id_of, self._statics = {EGO: 0, **ids}, {}
        warm = round(self.scenario.traffic.warmup_s / SIM_STEP_S)
        taken = self._taken_over()
        if taken is not None and taken.depart_s is not None:
            # the ego departs in the step its vehicle would (with the others of that time: a state
            # saved before their insertion step would lose them)
            warm = max(warm, math.ceil(taken.depart_s / SIM_STEP_S - 1e-9))
        for _ in range(warm):
            libsumo.simulationStep()
        if taken is not None:
            self._insert_taken_over(taken)
        else:
            self._insert_ego()
        self._origin, self._log = self._save_state(), []
        _Process.active = None  # restart from the origin too, as every branch will
        _Process.fresh = self  # what is loaded is this handle's warm-up (`go_on_in_memory`)
        self._t = 0.0
        self._scene = self._read_scene(np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
        return self._scene

    def go_on_in_memory(self) -> None:
        """Right after `reset`: go on from the simulation loaded now instead of restarting from
        the origin state file. A world that never reloads (forked branches, `epgsim.branching.nodes`,
        `epgsim.data.episodes`) keeps the other vehicles' lane changes under way, which a
        reload restarts (SUMO saves no lane-change progress)."""
        if _Process.fresh is not self or _Process.active is not None or self._log or self._closed:
            raise SumoError("go_on_in_memory: only right after reset")
        _Process.active = self

    def _taken_over(self):
        """The route files' vehicle the ego takes over (`epgsim.sumo_routes.RouteVehicle`), or None."""
        s = self.scenario
        if s.ego.take_over is None:
            return None
        from epgsim.sumo_routes import read_route_files

        files = read_route_files([Path(p) for p in s.road.route_files], Path(s.road.net_file))
        return next(v for v in files.vehicles if v.id == s.ego.take_over)

    def _world(self, front: np.ndarray) -> np.ndarray:
        """Network positions (n, 2) [m] in the world frame (a generated road: as they are)."""
        return front if self.frame is None else self.frame.to_world(front)

    def _insert_taken_over(self, v) -> None:
        """The ego where the route files' vehicle ``v`` departs, at its speed, on its route."""
        from epgsim.sumo_files import read_net

        s = self.scenario
        net = read_net(s.road.net_file)
        front = v.start_point(net)
        if front is None:
            raise SumoError(f"ego.take_over: vehicle {v.id!r} has no numeric departure lane and position")
        lane = net.getEdge(v.edges[0]).getLanes()[v.depart_lane]
        wxy = self.frame.to_world(np.array([front]))  # the ego starts along the road (heading 0)
        L = s.ego.length_m
        x0, y0 = float(wxy[0, 0] - L / 2.0), float(wxy[0, 1])
        v0 = min(v.depart_speed_mps or 0.0, lane.getSpeed())
        libsumo.route.add("r_ego", list(v.edges))
        libsumo.vehicle.add(EGO, "r_ego", typeID=EGO_TYPE, depart="now", departSpeed=str(v0))
        ego_lane = int(self.road.lane_of_y(y0))
        self._ego = EgoState(x_m=x0, y_m=y0, speed_mps=v0, lane=ego_lane, length_m=L, width_m=s.ego.width_m)
        self._apply_ego_settings()
        self._place_ego(self._ego)
        libsumo.simulationStep()
        self._after_step(self._ego)

    def _insert_ego(self) -> None:
        """Add the ego at ``ego.start_x_m`` in its lane. Vehicles of that lane closer to its place
        than the gap a spawned vehicle keeps are removed first, as `epgsim.sim.highway` does:
        the larger of the ego's (IDM s0 + v0 T / 2) and the vehicle's own (minGap + v tau / 2),
        measured where the vehicle will be when the ego appears (after the one step that places
        it: a follower at 17 m/s closes 3.4 m in it; until 2026-12-17, commit 33f6194, one was left
        0.28 m behind).
        Its speed, unless ``ego.speed_mps`` is set, is the mean of that lane's vehicles within
        60 m, those removed included (until 2026-12-17: excluded)."""
        s = self.scenario
        x0 = s.ego_start_x_m
        y0 = self.road.lane_center_y(s.ego.lane)
        L = s.ego.length_m
        b = s.traffic.behaviour
        in_lane = []  # (id, centre x after the insertion step [m], length [m], speed [m/s])
        ids = libsumo.vehicle.getIDList()
        fronts = self._world(np.array([libsumo.vehicle.getPosition(v) for v in ids], float).reshape(-1, 2))
        for vid, (fx, fy) in zip(ids, fronts):
            if abs(fy - y0) < self.road.lane_width_m / 2:
                length, v = libsumo.vehicle.getLength(vid), libsumo.vehicle.getSpeed(vid)
                in_lane.append((vid, fx - length / 2.0 + v * SIM_STEP_S, length, v))
        speeds = [v for _, cx, _, v in in_lane if abs(cx - x0) < 60.0]
        v0 = s.ego.speed_mps if s.ego.speed_mps is not None else (float(np.mean(speeds)) if speeds else 0.6 * s.road.speed_limit_mps)
        v0 = min(v0, self._speed_limit_at(x0))  # never above what the road allows there
        ego_req = self.limits.idm_min_gap_m + v0 * self.limits.idm_time_headway_s / 2.0
        for vid, cx, length, v in in_lane:
            gap = abs(cx - x0) - (length + L) / 2.0
            if gap < max(ego_req, b.min_gap_m + v * b.time_headway_s / 2.0):
                libsumo.vehicle.remove(vid)  # make room
        # SUMO refuses a departure above the departure edge's limit; the ego's own speed is
        # epgsim's (`EgoState`, placed by moveToXY every step), so the ego may drive faster
        first_edge = libsumo.route.getEdges("r_main")[0]
        depart_speed = min(v0, 45.0, libsumo.lane.getMaxSpeed(f"{first_edge}_0"))
        route = "r_main"
        if self.frame is not None:  # on a user's network the ego departs on the edge it starts on
            route = self._route_from(x0, y0)
        libsumo.vehicle.add(EGO, route, typeID=EGO_TYPE, depart="now", departSpeed=str(depart_speed))
        self._ego = EgoState(x_m=x0, y_m=y0, speed_mps=v0, lane=s.ego.lane, length_m=L, width_m=s.ego.width_m)
        self._apply_ego_settings()
        self._place_ego(self._ego)
        libsumo.simulationStep()
        self._after_step(self._ego)

    def _speed_limit_at(self, x_m: float) -> float:
        """The speed limit [m/s] of the road at ``x_m`` along it (a generated road's bottleneck
        included)."""
        s = self.scenario
        b = s.road.bottleneck
        if b is not None and b.start_x_m <= x_m < b.start_x_m + b.length_m:
            return min(s.road.speed_limit_mps, b.speed_limit_mps)
        return s.road.speed_limit_mps

    def _route_from(self, x_m: float, y_m: float) -> str:
        """A route ``r_ego`` along the road's route from the edge under world point (x, y)."""
        route = list(self.scenario.road.route)
        X, Y = self.frame.to_network(x_m, y_m)
        try:
            edge = libsumo.simulation.convertRoad(X, Y, False, "passenger")[0]
        except libsumo.TraCIException:
            edge = route[0]
        libsumo.route.add("r_ego", route[route.index(edge):] if edge in route else [edge])
        return "r_ego"

    def _apply_ego_settings(self) -> None:
        # TraCI settings are not in SUMO's state files: set again after every (re)load.
        libsumo.vehicle.setLaneChangeMode(EGO, 0)
        libsumo.vehicle.setSpeedMode(EGO, 0)

    def _place_ego(self, e: EgoState) -> None:
        h = e.heading_rad
        fx = e.x_m + e.length_m / 2.0 * math.cos(h)
        fy = e.y_m + e.length_m / 2.0 * math.sin(h)
        if self.frame is not None:  # world frame -> the network's coordinates
            h += self.frame.direction_at(fx)
            fx, fy = self.frame.to_network(fx, fy)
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
        else:  # a fresh process (a branch worker, `epgsim.branching.processes`)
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

    def _save_state(self) -> Path:
        # unique across the branch worker processes (`epgsim.branching.processes`), whose pids may repeat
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
        far = np.flatnonzero(self._world(front)[:, 0] > x_m)
        for i in far:
            if ids[i] != EGO:
                libsumo.vehicle.remove(ids[i])
        self._candidates = None  # the next step reads them all
        return int(far.size)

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
        played and rebased, or a snapshot of one of its branches (`epgsim.branching`); this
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

    def continue_from(self, snapshot: "SumoBackend", last: bool) -> "SumoBackend":
        """`Backend.continue_from`: this handle (``last``) or, while other groups still go on from
        it, a branch of it adopts ``snapshot`` (which is then closed; its state file is the new
        origin), so the work directory's lifetime stays with the handles that own it."""
        h = self if last else self.branch()
        h.adopt(snapshot)
        snapshot.close()
        return h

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
