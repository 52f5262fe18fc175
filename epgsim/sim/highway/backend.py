"""highway-env backend, `HighwayBackend`: its lifecycle (reset, the ego's insertion, stepping),
exact branching by deep copy (one copy shared by the branches of an unchanged state until each is
first used), and the `epgsim.sim.base.Backend` abilities of the closed loop.

The traffic (`epgsim.sim.highway.traffic`) and the Scenes (`epgsim.sim.highway.scene`) are
mixins of `HighwayBackend`; the road is `epgsim.sim.highway.road`, the vehicles
`epgsim.sim.highway.vehicles`. The ego is posed every frame (three 1/15 s frames per `STEP_S`)
from `epgsim.sim.ego.step_ego`.
"""

from __future__ import annotations

import copy
import math

import gymnasium
import highway_env  # noqa: F401  (registers the highway-env environments with gymnasium)
import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.objects import Obstacle

from epgsim.core import KEEP, STEP_S, EgoCommand, Scene
from epgsim.scenario import Scenario
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, step_ego
from epgsim.sim.highway.road import ROAD_RUN_IN_M, ROAD_RUN_OUT_M, FastRoad, RampRule, SpeedZone, build_network
from epgsim.sim.highway.scene import SceneMixin
from epgsim.sim.highway.traffic import TrafficMixin
from epgsim.sim.highway.vehicles import HW_BAKED_LENGTH_M, EgoVehicle

FRAMES_PER_STEP = 3
FRAME_S = STEP_S / FRAMES_PER_STEP  # 1/15 s, highway-env's usual simulation frequency
MAX_WARMUP_S = 10.0


def ego_limits(s: Scenario) -> EgoLimits:
    """The ego's limits, as the SUMO backend builds them."""
    return EgoLimits(accel_max_mps2=s.ego.comfort.accel_max_mps2, decel_max_mps2=s.ego.comfort.decel_max_mps2,
                     idm_desired_speed_mps=s.road.speed_limit_mps)


def _copy_generator(g: np.random.Generator) -> np.random.Generator:
    """Exact copy of a Generator, 7x faster than deepcopy."""
    h = np.random.Generator(type(g.bit_generator)(0))
    h.bit_generator.state = g.bit_generator.state
    return h


#: The backend's mutable state (``_st``): entries copied by branch() and entries shared
#: because their values are immutable (numbers, frozen dataclasses, NamedTuples, arrays that are
#: never written after creation).
_ST_COPIED = frozenset({"road", "ego", "rng", "pending", "reported"})
_ST_SHARED = frozenset({"next_vid", "step", "ego_state", "scene", "ramp_next_t", "ramp_pending", "static",
                        "noise_key"})


class _Frozen:
    """A deep copy of a backend state that nobody steps, shared by the handles that `branch`
    made from one unchanged state until each needs its own (`HighwayBackend._st`): the last of
    them takes it as it is, the others copy it. ``users``: the handles (and the branching
    handle's cache) holding it."""

    __slots__ = ("state", "users", "copy")

    def __init__(self, state: dict, copy_state):
        self.state, self.users, self.copy = state, 0, copy_state

    def take(self) -> dict:
        self.users -= 1
        return self.state if self.users == 0 else self.copy(self.state)


class HighwayBackend(TrafficMixin, SceneMixin):
    """`Backend` on highway-env (`epgsim.sim.highway`). Construct with a validated `Scenario`.

    ``fast_road=False`` uses highway-env's stock `Road` (same results, slower; for checks).
    """

    name = "highway_env"
    #: branches are deep copies (`branch`), never forks of a live simulation; the closed loop plays
    #: them in worker processes, pickled (`epgsim.branching.copies`), or in this process
    forks_live = False
    #: Scenes hold the whole moving window (`WINDOW_BACK_M` behind to `WINDOW_FRONT_M` ahead of
    #: the ego) whatever this is set to: highway-env simulates no more than that
    scene_radius_m = math.inf
    #: no files of its own
    workdir = None

    @staticmethod
    def warmup_seconds(scenario: Scenario) -> float:
        """The scenario's warm-up, at most `MAX_WARMUP_S` (the moving window fills quickly)."""
        return min(scenario.traffic.warmup_s, MAX_WARMUP_S)

    def __init__(self, scenario: Scenario, collisions: str = "all", *, fast_road: bool = True):
        """``collisions``: accepted for the protocol; highway-env always reports every collision."""
        self.scenario = scenario
        self.fast_road = fast_road
        s = scenario
        self.n_lanes = s.road.lanes
        self.lane_width = s.road.lane_width_m
        self.geometry = RoadGeometry(s.road.lanes, s.road.lane_width_m)
        self.limits = ego_limits(s)
        self._y_flip = self.n_lanes * self.lane_width  # y_world = _y_flip - y_hw
        self.network = build_network(s)
        self._ramp_rule = None
        if s.road.ramp is not None:
            self._ramp_rule = RampRule(self.n_lanes, s.road.ramp.merge_x_m, s.road.ramp.accel_lane_length_m,
                                       2.0 * s.traffic.behaviour.lc_cooperative)
        bn = s.road.bottleneck
        self._zone = None if bn is None else SpeedZone(bn.start_x_m, bn.start_x_m + bn.length_m, bn.speed_limit_mps)
        self._flows = self._lane_flows()
        mix = s.traffic.mix
        self._mix_cdf = np.cumsum([mix.car, mix.truck, mix.motorcycle])
        self._x_lo = -ROAD_RUN_IN_M
        self._x_hi = s.road.length_m + ROAD_RUN_OUT_M
        self._env = None
        self._state: dict | None = None  # everything a branch copies (see branch()), via `_st`
        self._frozen: _Frozen | None = None  # a branch's state until it is first needed
        self._template: _Frozen | None = None  # the copy that branches of the present state share
        self._closed = False
        self.env  # build the holder now (headless): fails early if highway-env is broken

    # -- the state ----------------------------------------------------------------------------
    @property
    def _st(self) -> dict | None:
        """The simulation's mutable state; a branch gets its own copy the first time it needs it.
        Whoever reads it may change it: the copy that branches of the present state share is
        dropped (`branch`)."""
        self._drop_template()
        frozen = self._frozen
        if frozen is not None:
            self._frozen = None
            self._state = frozen.take()
        return self._state

    @_st.setter
    def _st(self, value: dict | None) -> None:
        self._drop_template()
        if self._frozen is not None:
            self._frozen.users -= 1
            self._frozen = None
        self._state = value

    def _peek(self) -> dict | None:
        """The state, to read only (a branch's shared copy is not taken)."""
        return self._frozen.state if self._frozen is not None else self._state

    def _drop_template(self) -> None:
        template = self._template
        if template is not None:
            self._template = None
            template.users -= 1

    def __getstate__(self) -> dict:
        """Pickled with its state: a branch's shared copy as its own."""
        d = dict(self.__dict__)
        if d["_frozen"] is not None:
            d["_state"] = d["_frozen"].state
        d["_frozen"] = d["_template"] = None
        return d

    # -- construction -----------------------------------------------------------------------
    @property
    def env(self):
        """The gymnasium env whose ``unwrapped`` holds this backend's Road (built lazily)."""
        if self._env is None:
            self._env = gymnasium.make("highway-v0", render_mode=None)
            if self._st is not None:
                self._hold_road()
        return self._env

    def _hold_road(self) -> None:
        u = self._env.unwrapped
        u.road = self._st["road"]
        u.vehicle = self._st["ego"]
        u.controlled_vehicles = [self._st["ego"]]

    # -- lifecycle ----------------------------------------------------------------------------
    def reset(self, seed: int) -> Scene:
        s = self.scenario
        seq = np.random.SeedSequence(int(seed))
        spawn_seq, road_seq, noise_seq = seq.spawn(3)
        road = FastRoad(self.network, np.random.default_rng(road_seq), fast=self.fast_road)
        rng = np.random.default_rng(spawn_seq)
        st = {
            "road": road, "rng": rng, "next_vid": 1, "step": 0, "ego": None, "ego_state": None,
            "scene": None, "pending": {}, "reported": set(),
            "ramp_next_t": None, "ramp_pending": None, "static": None,
            "noise_key": int(noise_seq.generate_state(2, np.uint64)[0]),
        }
        self._st = st
        if s.road.ramp is not None:
            r = s.road.ramp
            end = [r.merge_x_m + r.accel_lane_length_m + 1.0, (self.n_lanes + 0.5) * self.lane_width]
            road.objects.append(Obstacle(road, end))  # closes the acceleration lane (merge-v0)
        warm = round(min(s.traffic.warmup_s, MAX_WARMUP_S) / STEP_S)
        x_ego = s.ego_start_x_m
        back, front = self._window(x_ego)
        for flow in self._flows:
            self._fill_lane(flow, back, front, rng)
        ramp_flow = self._ramp_flow()
        if ramp_flow is not None:
            r = s.road.ramp
            lo = max(back, r.merge_x_m - r.ramp_length_m)
            hi = min(front, r.merge_x_m + r.accel_lane_length_m - 10.0)
            if hi > lo:
                self._fill_lane(ramp_flow, lo, hi, rng)
            first = rng.exponential(3600.0 / r.demand_vph) if r.demand_vph > 0 else math.inf
            st["ramp_next_t"] = -warm * STEP_S + first
            st["ramp_pending"] = self._draw_spec(rng)
        self._insert_ego(x_ego)
        for flow in self._flows:
            for side in ("back", "front"):
                st["pending"][(flow.lane, side)] = self._draw_spec(rng)
        if self._env is not None:
            self._hold_road()
        st["step"] = -warm
        st["scene"] = self._extract(np.zeros((0, 2), np.int64))
        for _ in range(warm):
            self.step(KEEP)
        st["scene"] = self._extract(np.zeros((0, 2), np.int64))  # t = 0, no events carried over
        return st["scene"]

    def _insert_ego(self, x0: float) -> None:
        s, st = self.scenario, self._st
        road = st["road"]
        lane = s.ego.lane
        L, Wd = s.ego.length_m, s.ego.width_m
        in_lane = [v for v in road.vehicles if v.lane_index[2] == lane]
        near = [v.speed for v in in_lane if abs(v.position[0] - x0) < 60.0]
        if s.ego.speed_mps is not None:
            v0 = s.ego.speed_mps
        elif near:
            v0 = float(np.mean(near))
        else:
            v0 = self._flows[lane].typical_speed if self._flows[lane].density > 0 else 0.6 * s.road.speed_limit_mps
        ego_req = self.limits.idm_min_gap_m + v0 * self.limits.idm_time_headway_s / 2.0
        keep = []
        for v in road.vehicles:  # clear the ego's place: bumper gaps as for a spawned vehicle
            if v.lane_index[2] == lane:
                gap = abs(v.position[0] - x0) - (v.LENGTH + L) / 2.0
                own = v.DISTANCE_WANTED - HW_BAKED_LENGTH_M + v.speed * v.TIME_WANTED / 2.0
                if gap < max(ego_req, own):
                    continue
            keep.append(v)
        road.vehicles[:] = keep
        y_world = self.geometry.lane_center_y(lane)
        ego = EgoVehicle(road, [x0, self._y_flip - y_world], 0.0, v0, L, Wd)
        road.vehicles.insert(0, ego)
        st["ego"] = ego
        st["ego_state"] = EgoState(x_m=x0, y_m=y_world, speed_mps=v0, lane=lane, length_m=L, width_m=Wd)
        st["static"] = None

    # -- stepping -----------------------------------------------------------------------------
    def step(self, command: EgoCommand = KEEP) -> Scene:
        st = self._st
        if st is None:
            raise RuntimeError("reset() first")
        road, ego = st["road"], st["ego"]
        states = step_ego(st["ego_state"], command, self.limits, self.geometry, st["scene"], FRAMES_PER_STEP)
        flip = self._y_flip
        ego.poses = [(e.x_m, flip - e.y_m, -e.heading_rad, math.hypot(e.speed_mps, e.lateral_speed_mps), e.speed_mps)
                     for e in states]
        self._update_noise()
        road.contacts.clear()
        for _ in range(FRAMES_PER_STEP):
            road.act()
            road.step(FRAME_S)
        st["ego_state"] = states[-1]
        st["step"] += 1
        collisions = self._new_collisions(road.contacts)
        road.contacts.clear()
        self._manage_window()
        st["scene"] = self._extract(collisions)
        return st["scene"]

    def bare_step(self) -> None:
        """The bare simulator loop for benchmarks: ``road.act(); road.step(1/15)`` x 3."""
        road = self._st["road"]
        for _ in range(FRAMES_PER_STEP):
            road.act()
            road.step(FRAME_S)
        road.contacts.clear()

    # -- branching ----------------------------------------------------------------------------
    def branch(self) -> "HighwayBackend":
        """An exact, independent copy: the road (vehicles, their drivers, ``road.np_random``),
        the ego, the spawn RNG and the spawn bookkeeping are copied; the lane network (never
        mutated), the last Scene, the ego's state and the drawn specs (immutable) are shared.
        Branches of one unchanged state share one copy (`_Frozen`) until each is first used: K
        branches that are only sent to other processes (`epgsim.branching.copies`) cost one copy."""
        frozen = self._frozen or self._template
        if frozen is None:
            if self._state is None:
                raise RuntimeError("reset() first")
            frozen = self._template = _Frozen(self._copy_state(self._state), self._copy_state)
            frozen.users += 1  # held by this handle until its state is next read
        child = object.__new__(HighwayBackend)
        child.__dict__.update(self.__dict__)
        child._state, child._frozen, child._template = None, frozen, None
        frozen.users += 1
        child._env = None
        child._closed = False
        return child

    def _copy_state(self, st: dict) -> dict:
        """An exact, independent copy of a state (`branch`)."""
        memo = {id(self.network): self.network}
        for lane in self.network.lanes_list():
            memo[id(lane)] = lane
        road = st["road"]
        memo[id(road.np_random)] = _copy_generator(road.np_random)
        new = dict(st)  # immutable values shared: see _ST_SHARED
        new["road"] = copy.deepcopy(road, memo)
        new["ego"] = memo[id(st["ego"])]
        new["rng"] = _copy_generator(st["rng"])
        new["pending"] = dict(st["pending"])
        new["reported"] = set(st["reported"])
        assert set(new) == _ST_COPIED | _ST_SHARED, "branch(): classify every state entry"
        return new

    def snapshot(self) -> "HighwayBackend":
        """`branch`: a deep copy leaves this handle undisturbed."""
        return self.branch()

    def continue_from(self, snapshot: "HighwayBackend", last: bool) -> "HighwayBackend":
        """``snapshot`` itself goes on (this handle is closed when no other group needs it)."""
        if last:
            self.close()
        return snapshot

    def discard(self) -> None:
        """`close`: a deep copy owns nothing else."""
        self.close()

    def adopt(self, other: "HighwayBackend") -> None:
        """Take over the simulation of ``other``, a copy of this handle's world (`branch`,
        `snapshot`); ``other`` may then be closed. Never needed by epgsim's runners here (the
        closed loop goes on from a snapshot itself, `continue_from`), stated for the protocol."""
        if self._closed:
            raise RuntimeError("this highway-env backend was closed")
        if other.network is not self.network or other.ego_state is None:
            raise ValueError("adopt: not a simulation of this handle's world")
        self._st = other._st
        if self._env is not None:
            self._hold_road()

    # -- closed-loop abilities that highway-env does not need (`Backend`) ----------------------
    def configure_closed_loop(self, prune_behind_m: float, far_ahead_m: float, scene_radius_m: float) -> None:
        """Nothing: the moving window already bounds the world and its Scenes."""

    def drop_far_ahead(self, from_x_m: float) -> int:
        """Nothing (0 vehicles): the window ahead is part of the world that branches share."""
        return 0

    def rebase(self) -> None:
        """Nothing: a deep copy has no saved state to start from."""

    def go_on_in_memory(self) -> None:
        """Nothing: the simulation is always in memory, never reloaded."""

    def activate(self) -> None:
        """Nothing: every handle holds its own simulation, ready to step."""

    @property
    def origin_file(self) -> None:
        """None: highway-env saves no state files."""
        return None

    # -- reading --------------------------------------------------------------------------
    @property
    def vehicle_count(self) -> int:
        st = self._peek()
        return len(st["road"].vehicles) if st is not None else 0

    @property
    def road(self) -> Road:
        return self._st["road"]

    @property
    def ego_vehicle(self) -> EgoVehicle:
        return self._st["ego"]

    @property
    def ego_state(self) -> EgoState:
        """The ego's exact kinematic state (what plans are realised from); None before reset."""
        st = self._peek()
        return st["ego_state"] if st is not None else None

    @property
    def road_geometry(self) -> RoadGeometry:
        return self.geometry

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._env is not None:
            self._env.close()
            self._env = None
        self._st = None

    def __enter__(self) -> "HighwayBackend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
