"""highway-env backend: IDM + MOBIL traffic in a moving window around epgsim's ego.

Frames. highway-env has x along the road, y growing to the RIGHT and lane 0 leftmost; the
world frame of `epgsim.sim.base` has y growing to the LEFT with 0 at the right edge of the
rightmost mainline lane. Here highway-env lane ``i`` has its centre at ``y_hw = (i + 0.5) W``,
so ``y_world = n_lanes * W - y_hw``, ``heading_world = -heading_hw``, ``vy_world = -vy_hw``,
and the lane numbers of both frames agree (0 leftmost, ``n_lanes`` = on-ramp/acceleration lane).

Road. One highway-env road segment ("a" -> "b") holds the ``n_lanes`` mainline lanes, all
``lane_width_m`` wide, from ``x = -ROAD_RUN_IN_M`` to ``length_m + ROAD_RUN_OUT_M`` (a run-in and
a run-out so that the moving window never leaves the lane geometry). For ``onramp`` roads the
same segment holds lane ``n_lanes`` right of the mainline: the ramp, modelled as a lane collinear
with its acceleration lane (a parallel ramp behind a gore line), from ``merge_x_m -
ramp_length_m`` to ``merge_x_m + accel_lane_length_m``, closed by an obstacle at its end as in
highway-env's merge-v0. Mainline vehicles never enter it (``forbidden``); ramp vehicles change
into the rightmost mainline lane only for ``x >= merge_x_m``, as soon as that is safe (MOBIL's
safety criterion, no incentive needed, the accepted braking growing towards the lane end),
adapting their speed to their future leader, while mainline drivers yield to them (`_RampRule`).
Arrivals are Poisson at ``demand_vph``. One segment keeps highway-env's neighbour search exact
(it does not look across segment boundaries unless told to, and when told to it maps lanes by
index, which would be wrong for a ramp).

Traffic. `IDMVehicle` subclasses with per-vehicle sizes (``LENGTH``/``WIDTH``/``diagonal`` as
instance attributes), per-vehicle IDM parameters from ``traffic.behaviour``, the IDM on bumper
gaps (`TrafficVehicle.acceleration`), lateral dynamics settling in
``behaviour.lane_change_duration_s``, no reversing, a bottleneck speed zone and a small Ornstein-Uhlenbeck
acceleration noise scaled by ``behaviour.imperfection``, drawn from a counter-based hash of
(seed, vehicle id, step) so that one vehicle's noise never depends on which others exist.
Only vehicles within ``[ego_x - WINDOW_BACK_M, ego_x + WINDOW_FRONT_M]`` live (highway-env's cost
grows quadratically with the count): leavers are removed and newcomers spawned at the edge where
traffic enters the window (behind when the rearmost vehicle of a lane is faster than the ego,
ahead when the frontmost is slower), length-aware, at gaps drawn from the lane's density.

Ego. `EgoVehicle` is a plain highway-env `Vehicle` that does not integrate itself: every frame
its pose is set from `epgsim.sim.ego.step_ego` (one call per `STEP_S`, three 1/15 s frames). It
is in ``road.vehicles``, so IDM followers react to it and MOBIL sees it as a driver wanting its
current speed.

Speed. `FastRoad` is a highway-env `Road` whose results are those of the stock one, bit for bit
(tested), computed with less Python: neighbour search from per-lane sorted lists built once per
``act()``, a vectorised pre-filter before highway-env's own pairwise collision check, and the
closest-lane lookup of straight parallel lanes in closed form.

Collisions. A pair is reported when highway-env's exact polygon test (separating axes on the
rotated rectangles, run for every pair that its own distance pre-check keeps) first finds the two
footprints intersecting, in the step in which that happens, once per pair per episode. Contacts
with the end-of-ramp obstacle are not reported (it is not a vehicle). highway-env then marks both
vehicles ``crashed``: traffic vehicles brake to a stop and stay there; the ego does not (it
follows its commands, base.py).
"""

from __future__ import annotations

import bisect
import copy
import math
from collections import deque
from typing import NamedTuple

import gymnasium
import highway_env  # noqa: F401  (registers the highway-env environments with gymnasium)
import numpy as np
from highway_env import utils as hw_utils
from highway_env.road.lane import AbstractLane, LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, Obstacle

from epgsim.scenario import Scenario, demand_per_lane_vph
from epgsim.sim.base import KEEP, STEP_S, Category, EgoCommand, Scene
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, step_ego

FRAMES_PER_STEP = 3
FRAME_S = STEP_S / FRAMES_PER_STEP  # 1/15 s, highway-env's usual simulation frequency
WINDOW_BACK_M = 150.0
WINDOW_FRONT_M = 200.0
ROAD_RUN_IN_M = WINDOW_BACK_M + 50.0
ROAD_RUN_OUT_M = 3000.0
MAX_WARMUP_S = 10.0
NODES = ("a", "b")

#: highway-env's IDM bakes a 5 m centre-to-centre term (two 5 m vehicles) into DISTANCE_WANTED.
HW_BAKED_LENGTH_M = ControlledVehicle.LENGTH

#: A lane's typical speed, to turn its demand [veh/h] into a density, is the speed of steady IDM
#: traffic of the mean driver carrying that flow (free branch of the fundamental diagram); a
#: demand above the lane's IDM capacity gives the capacity state (an uncongested road carries at
#: most its capacity; congestion needs a bottleneck, as in SUMO). Defaults: "free" (1,000) ~28 m/s
#: and ~17 vehicles in the window on 5 lanes, "moderate" (2,100) ~17.6 m/s and ~57.
FD_GRID = 4000

# Vehicle classes: sizes [m] and behaviour modifiers relative to traffic.behaviour.
CAR_LENGTH_M = (4.5, 5.0)
CAR_WIDTH_M = (1.8, 1.9)
TRUCK_LENGTH_M = (12.0, 16.0)
TRUCK_WIDTH_M = 2.5
MOTO_LENGTH_M = 2.2
MOTO_WIDTH_M = 0.8
TRUCK_SPEED_FACTOR = 0.85  # trucks want 85% of a car driver's speed
TRUCK_ACCEL_FACTOR = 0.5
TRUCK_DECEL_FACTOR = 0.8
TRUCK_HEADWAY_EXTRA_S = 0.3
MOTO_ACCEL_FACTOR = 1.3
TRUCK_LANE_CHANGE_FACTOR = 1.5
ACC_LIMIT_MPS2 = 8.0  # highway-env's ACC_MAX (6) clips braking too: allow emergency braking
MIN_IDM_GAP_M = 0.1  # bumper gap floor in the IDM interaction term
MIN_MERGE_SPEED_MPS = 3.0

NOISE_TAU_S = 2.0  # correlation time of the acceleration noise
NOISE_ACC_PER_IMPERFECTION = 0.4  # [m/s^2] noise std per unit of behaviour.imperfection

_M64 = (1 << 64) - 1


def ego_limits(s: Scenario) -> EgoLimits:
    """The ego's limits, as the SUMO backend builds them."""
    return EgoLimits(accel_max_mps2=s.ego.comfort.accel_max_mps2, decel_max_mps2=s.ego.comfort.decel_max_mps2,
                     idm_desired_speed_mps=s.road.speed_limit_mps)


# ------------------------------------------------------------------------------------------
# Road
# ------------------------------------------------------------------------------------------
class _NeighbourIndex:
    """Per-lane sorted positions of every road object, valid while positions do not change."""

    __slots__ = ("items", "slot", "x", "y", "lanes")

    def __init__(self, road: Road):
        self.items = [o for o in road.vehicles + road.objects if not isinstance(o, Landmark)]
        self.slot = {id(o): k for k, o in enumerate(self.items)}
        pos = np.array([o.position for o in self.items], dtype=float).reshape(-1, 2)
        self.x, self.y = pos[:, 0], pos[:, 1]
        self.lanes: dict = {}

    def lane(self, lane: AbstractLane):
        entry = self.lanes.get(id(lane))
        if entry is None:
            # Straight lane: the same arithmetic as StraightLane.local_coordinates.
            dx, dy = self.x - lane.start[0], self.y - lane.start[1]
            s = dx * lane.direction[0] + dy * lane.direction[1]
            lat = dx * lane.direction_lateral[0] + dy * lane.direction_lateral[1]
            on = np.abs(lat) <= lane.width / 2 + 1  # AbstractLane.on_lane(margin=1)
            on &= (s >= -lane.VEHICLE_LENGTH) & (s < lane.length + lane.VEHICLE_LENGTH)
            idx = np.flatnonzero(on)
            order = idx[np.lexsort((idx, s[idx]))]
            entry = (s.tolist(), s[order].tolist(), order.tolist())
            self.lanes[id(lane)] = entry
        return entry


class FastRoad(Road):
    """A highway-env `Road` computing exactly what the stock one computes, faster.

    Requires every lane to be a `StraightLane` along +x (what `HighwayBackend` builds).
    ``contacts`` collects the (id, id) pairs whose footprints highway-env found intersecting.
    """

    def __init__(self, network: RoadNetwork, np_random: np.random.Generator, fast: bool = True):
        super().__init__(network=network, vehicles=[], road_objects=[], np_random=np_random, record_history=False)
        self.fast = fast
        self.contacts: list[tuple[int, int]] = []
        self._index: _NeighbourIndex | None = None
        lanes = []
        for _from, tos in network.graph.items():
            for _to, group in tos.items():
                for i, lane in enumerate(group):
                    ok = isinstance(lane, StraightLane) and type(lane) is StraightLane
                    ok = ok and lane.direction[0] == 1.0 and lane.direction[1] == 0.0
                    if not ok:
                        raise ValueError("FastRoad needs straight lanes along +x")
                    lanes.append(((_from, _to, i), float(lane.start[0]), float(lane.start[1]), float(lane.length)))
        self.lane_table = tuple(lanes)

    def act(self) -> None:
        if not self.fast:
            return super().act()
        self._index = _NeighbourIndex(self)
        try:
            for vehicle in self.vehicles:
                vehicle.act()
        finally:
            self._index = None

    def neighbour_vehicles(self, vehicle, lane_index=None):
        index = self._index
        lane_index = lane_index or vehicle.lane_index
        if index is None or not lane_index or self.neighbour_vehicles_connected_lanes:
            return super().neighbour_vehicles(vehicle, lane_index)
        k = index.slot.get(id(vehicle))
        if k is None:
            return super().neighbour_vehicles(vehicle, lane_index)
        s_all, s_sorted, order = index.lane(self.network.get_lane(lane_index))
        s = s_all[k]
        pos = bisect.bisect_left(s_sorted, s)
        n = len(order)
        # Front: smallest s_v >= s; among equal s_v the LAST in list order (stock replaces on <=).
        front = None
        j = pos
        while j < n and order[j] == k:
            j += 1
        if j < n:
            s_front = s_sorted[j]
            front = order[j]
            j += 1
            while j < n and s_sorted[j] == s_front:
                if order[j] != k:
                    front = order[j]
                j += 1
        # Rear: largest s_v < s; among equal s_v the FIRST in list order (stock replaces on >).
        rear = None
        j = pos - 1
        if j >= 0:
            s_rear = s_sorted[j]
            while j - 1 >= 0 and s_sorted[j - 1] == s_rear:
                j -= 1
            rear = order[j]
        items = index.items
        return (items[front] if front is not None else None), (items[rear] if rear is not None else None)

    def closest_lane_index(self, position: np.ndarray, heading: float):
        """`RoadNetwork.get_closest_lane_index` for straight lanes along +x, in closed form."""
        x, y = float(position[0]), float(position[1])
        angle = abs((float(heading) + math.pi) % (2 * math.pi) - math.pi)
        best, best_d = None, math.inf
        for lane_index, sx, sy, length in self.lane_table:
            s = x - sx
            d = abs(y - sy) + max(s - length, 0.0) + max(0.0 - s, 0.0) + angle
            if d < best_d:
                best, best_d = lane_index, d
        return best

    def step(self, dt: float) -> None:
        vehicles = self.vehicles
        for vehicle in vehicles:
            vehicle.step(dt)
        if not self.fast:
            for i, vehicle in enumerate(vehicles):
                for other in vehicles[i + 1:]:
                    vehicle.handle_collisions(other, dt)
                for other in self.objects:
                    vehicle.handle_collisions(other, dt)
            return
        n = len(vehicles)
        objects = self.objects
        if n < 2:
            pairs_i = pairs_j = ()
        else:
            p = np.array([v.position for v in vehicles], dtype=float)
            diag = np.array([v.diagonal for v in vehicles], dtype=float)
            speed = np.array([v.speed for v in vehicles], dtype=float)
            dx = p[:, None, 0] - p[None, :, 0]
            dy = p[:, None, 1] - p[None, :, 1]
            # Superset of the pairs that pass highway-env's own pre-check (norm <= reach):
            # handle_collisions() repeats that check, so the outcome is the stock one.
            reach = (diag[:, None] + diag[None, :]) / 2 + speed[:, None] * dt + 1e-6
            close = np.triu(dx * dx + dy * dy <= reach * reach * (1 + 1e-9), 1)
            pairs_i, pairs_j = np.nonzero(close)
            pairs_i, pairs_j = pairs_i.tolist(), pairs_j.tolist()
        if not objects:
            for i, j in zip(pairs_i, pairs_j):
                vehicles[i].handle_collisions(vehicles[j], dt)
            return
        m, q = len(pairs_i), 0
        for i, vehicle in enumerate(vehicles):  # stock order: pairs (i, j > i), then objects
            while q < m and pairs_i[q] == i:
                vehicle.handle_collisions(vehicles[pairs_j[q]], dt)
                q += 1
            for other in objects:
                vehicle.handle_collisions(other, dt)


# ------------------------------------------------------------------------------------------
# Vehicles
# ------------------------------------------------------------------------------------------
_IMMUTABLE = frozenset({float, int, bool, str, type(None), np.float64, np.int64, np.bool_})
#: Attributes holding immutable values (tuples of str/int, lanes never mutated, NamedTuples).
_SHARED_ATTRS = frozenset({"lane", "lane_index", "target_lane_index", "ramp", "zone"})


class _Tracked:
    """Mixin: stable id, category, contact recording, fast closest-lane update."""

    vid: int = -1
    category: int = int(Category.CAR)
    collecting_data = False  # highway-env's regression-data recording (LinearVehicle & co)

    def __deepcopy__(self, memo):
        """Exact copy with less work than the generic one: immutable attributes (numbers, lane
        indices, the lane geometry, drivers' rules) are shared, mutable ones copied."""
        new = self.__class__.__new__(self.__class__)
        memo[id(self)] = new
        d = self.__dict__.copy()
        for key, value in d.items():
            if key in _SHARED_ATTRS or type(value) in _IMMUTABLE:
                continue
            t = type(value)
            if t is np.ndarray:
                d[key] = value.copy()
            elif t is dict and key == "action":
                d[key] = dict(value)
            elif t is deque and not value:
                d[key] = deque(maxlen=value.maxlen)
            elif t is list and not value:
                d[key] = []
            elif key == "road" and id(value) in memo:
                d[key] = memo[id(value)]
            else:
                d[key] = copy.deepcopy(value, memo)
        new.__dict__.update(d)
        return new

    def _set_size(self, length: float, width: float) -> None:
        self.LENGTH = float(length)
        self.WIDTH = float(width)
        self.diagonal = math.sqrt(self.LENGTH**2 + self.WIDTH**2)  # cached by highway-env

    def _is_colliding(self, other, dt):
        result = super()._is_colliding(other, dt)
        if result[0]:
            other_id = getattr(other, "vid", -1)
            if other_id >= 0:
                self.road.contacts.append((self.vid, other_id))
        return result

    def on_state_update(self) -> None:
        road = self.road
        if road is None:
            return
        if getattr(road, "fast", False):
            self.lane_index = road.closest_lane_index(self.position, self.heading)
        else:
            self.lane_index = road.network.get_closest_lane_index(self.position, self.heading)
        self.lane = road.network.get_lane(self.lane_index)


class Spec(NamedTuple):
    """A drawn vehicle: class, size and driver (SI units)."""

    category: int
    length: float
    width: float
    time_headway: float
    min_gap: float
    accel: float
    decel: float
    desired_speed: float
    gap_draw: float  # Exp(1), scales the random part of the gap it is spawned at

    def required_gap(self, speed: float) -> float:
        """Smallest bumper gap [m] to its neighbours at which it may be spawned."""
        return self.min_gap + max(speed, 0.0) * self.time_headway / 2.0


class TrafficVehicle(_Tracked, IDMVehicle):
    """IDM + MOBIL with its own size and driver, a bumper-to-bumper desired gap, no reversing."""

    ACC_MAX = ACC_LIMIT_MPS2

    def configure(self, vid: int, spec: Spec, behaviour, ramp: "_RampRule | None",
                  zone: "_SpeedZone | None") -> "TrafficVehicle":
        self.vid = vid
        self.category = int(spec.category)
        self._set_size(spec.length, spec.width)
        self.TIME_WANTED = spec.time_headway
        self.DISTANCE_WANTED = spec.min_gap + HW_BAKED_LENGTH_M  # highway-env's convention
        self.COMFORT_ACC_MAX = spec.accel
        self.COMFORT_ACC_MIN = -spec.decel
        self.target_speed = spec.desired_speed
        self.POLITENESS = 0.25 * behaviour.lc_cooperative
        self.LANE_CHANGE_MIN_ACC_GAIN = min(2.0, 0.2 / max(behaviour.lc_speed_gain, 0.1))
        self.LANE_CHANGE_MAX_BRAKING_IMPOSED = min(2.0, spec.decel)
        # highway-env's lateral controller is first order (time constant 1 / KP_LATERAL, 0.6 s
        # stock: lane changes in under 2 s, trucks swinging their rear into the next lane):
        # settle in the scenario's lane-change duration (3 time constants), trucks 1.5x slower.
        tau = behaviour.lane_change_duration_s / 3.0
        if spec.category == Category.TRUCK:
            tau *= TRUCK_LANE_CHANGE_FACTOR
        self.KP_LATERAL = 1.0 / tau
        self.noise = 0.0
        self.ramp = ramp
        self.zone = zone
        return self

    # -- longitudinal (IDM) ---------------------------------------------------------------
    def acceleration(self, ego_vehicle, front_vehicle=None, rear_vehicle=None) -> float:
        """IDM acceleration of ``ego_vehicle`` (any vehicle: MOBIL evaluates others too), with
        that vehicle's own parameters when it has them, its own desired speed (not clipped to
        the lane's limit: speed factors above 1 are drivers above the limit), the speed zone of
        a bottleneck, and the interaction term on BUMPER gaps: highway-env divides centre
        distances, (s* + l) / (s + l) with l = (L + L') / 2, which stays finite when the bumpers
        touch, so long vehicles crept into their leaders at low speed; here (s* / s)^2 grows
        without bound as s -> 0, as in the IDM, with Treiber's s* = s0 + max(0, v T + v dv /
        (2 sqrt(a b))) (never below the jam gap: a faster leader alongside is no free road)."""
        if not ego_vehicle or not isinstance(ego_vehicle, Vehicle):
            return 0.0
        p = ego_vehicle if isinstance(ego_vehicle, TrafficVehicle) else self
        v0 = getattr(ego_vehicle, "target_speed", 0.0)
        if self.zone is not None:
            v0 = self.zone.cap(float(ego_vehicle.position[0]), v0, p.COMFORT_ACC_MIN)
        v = max(ego_vehicle.speed, 0.0)
        a = p.COMFORT_ACC_MAX * (1.0 - (v / abs(hw_utils.not_zero(v0))) ** p.DELTA)
        if front_vehicle:
            half = (ego_vehicle.LENGTH + front_vehicle.LENGTH) / 2.0
            gap = ego_vehicle.lane_distance_to(front_vehicle) - half
            s_star = self.desired_gap(ego_vehicle, front_vehicle) - half
            a -= p.COMFORT_ACC_MAX * (s_star / max(gap, MIN_IDM_GAP_M)) ** 2
        return a

    def desired_gap(self, ego_vehicle, front_vehicle=None, projected: bool = True) -> float:
        """IDM s* as a CENTRE-to-centre distance, highway-env's convention (its callers compare it
        with centre distances): the bumper-to-bumper s* plus half of both lengths, which replaces
        the 5 m that highway-env bakes into DISTANCE_WANTED (= jam gap + 5 m here, as there)."""
        p = ego_vehicle if isinstance(ego_vehicle, TrafficVehicle) else self
        d0 = p.DISTANCE_WANTED - HW_BAKED_LENGTH_M + (ego_vehicle.LENGTH + front_vehicle.LENGTH) / 2.0
        ab = -p.COMFORT_ACC_MAX * p.COMFORT_ACC_MIN
        if projected:
            dv = float(np.dot(ego_vehicle.velocity - front_vehicle.velocity, ego_vehicle.direction))
        else:
            dv = ego_vehicle.speed - front_vehicle.speed
        v = ego_vehicle.speed
        return d0 + max(0.0, v * p.TIME_WANTED + v * dv / (2.0 * math.sqrt(ab)))

    def act(self, action=None) -> None:
        super().act(action)
        if self.crashed:
            return
        ramp = self.ramp
        if ramp is not None:
            if self.lane_index[2] == ramp.lane - 1 and ramp.yield_braking > 0:
                self._yield_to_merger(ramp)
            elif self.lane_index[2] == ramp.lane and self.target_lane_index == self.lane_index:
                self._slot_in(ramp)
        if self.noise:
            a = float(self.action["acceleration"]) + self.noise
            self.action["acceleration"] = min(max(a, -self.ACC_MAX), self.ACC_MAX)

    def _yield_to_merger(self, ramp: "_RampRule") -> None:
        x = float(self.position[0])
        if not ramp.merge_x - ramp.yield_lookback_m - 100.0 <= x <= ramp.merge_x + ramp.accel_length:
            return
        merger, _ = self.road.neighbour_vehicles(self, (self.lane_index[0], self.lane_index[1], ramp.lane))
        if not isinstance(merger, TrafficVehicle) or merger.lane_index[2] != ramp.lane:
            return
        if merger.position[0] < ramp.merge_x - ramp.yield_lookback_m:
            return
        a = self.acceleration(ego_vehicle=self, front_vehicle=merger)
        if a >= -ramp.yield_braking:
            self.action["acceleration"] = min(self.action["acceleration"], a)

    def _slot_in(self, ramp: "_RampRule") -> None:
        """A merger adapts to the leader it will have in the mainline (gap seeking)."""
        if self.position[0] < ramp.merge_x - ramp.yield_lookback_m:
            return
        leader, _ = self.road.neighbour_vehicles(self, (self.lane_index[0], self.lane_index[1], ramp.lane - 1))
        if leader is None:
            return
        a = self.acceleration(ego_vehicle=self, front_vehicle=leader)
        if a >= -ramp.urgent_braking:
            self.action["acceleration"] = min(self.action["acceleration"], a)

    def step(self, dt: float) -> None:
        super().step(dt)
        if self.speed < 0.0:  # IDM asks for negative speeds when a vehicle stops too close
            self.speed = 0.0

    # -- lateral (MOBIL, ramp merging) ----------------------------------------------------
    def change_lane_policy(self) -> None:
        ramp = self.ramp
        if ramp is not None and self.lane_index[2] == ramp.lane:
            if self.target_lane_index == self.lane_index and self.position[0] >= ramp.merge_x:
                target = (self.lane_index[0], self.lane_index[1], ramp.lane - 1)
                if self._merge_is_safe(target):
                    self.target_lane_index = target
            return
        super().change_lane_policy()

    def _merge_is_safe(self, target) -> bool:
        """Start a merge only when moving (highway-env's lateral controller turns up to 45 degrees
        at walking pace), with room left before the lane end to cross into the target lane
        (about one lateral time constant), and without imposing more than the accepted braking."""
        ramp = self.ramp
        v = float(self.speed)
        room = ramp.merge_x + ramp.accel_length - (float(self.position[0]) + self.LENGTH / 2.0)
        if v < MIN_MERGE_SPEED_MPS or room < v / self.KP_LATERAL + 5.0:
            return False
        leader, follower = self.road.neighbour_vehicles(self, target)
        limit = -self.ramp.braking_accepted(float(self.position[0]), self.LANE_CHANGE_MAX_BRAKING_IMPOSED)
        for back, front in ((follower, self), (self, leader)):
            if back is None or front is None:
                continue
            gap = abs(front.position[0] - back.position[0]) - (front.LENGTH + back.LENGTH) / 2.0
            if gap <= 1.0 or self.acceleration(ego_vehicle=back, front_vehicle=front) < limit:
                return False
        return True


class EgoVehicle(_Tracked, Vehicle):
    """epgsim's ego inside highway-env: posed from `step_ego` every frame, never integrated."""

    def __init__(self, road, position, heading: float, speed: float, length: float, width: float):
        super().__init__(road, position, heading, speed)
        self.vid = 0
        self.category = int(Category.CAR)
        self._set_size(length, width)
        self.target_speed = speed  # what MOBIL of others assumes the ego wants
        self.poses: list[tuple[float, float, float, float, float]] = []

    def act(self, action=None) -> None:
        pass

    def step(self, dt: float) -> None:
        if self.poses:
            x, y, heading, speed, speed_x = self.poses.pop(0)
            self.position[0] = x
            self.position[1] = y
            self.heading = heading
            self.speed = speed
            self.target_speed = speed_x
        else:  # bare_step: constant velocity
            self.position += self.speed * np.array([math.cos(self.heading), math.sin(self.heading)]) * dt
        self.impact = None  # collisions do not push the ego off its commanded path
        self.on_state_update()


# ------------------------------------------------------------------------------------------
# Scenario helpers
# ------------------------------------------------------------------------------------------
class _RampRule(NamedTuple):
    """Ramp vehicles merge from lane ``lane`` into ``lane - 1`` for ``merge_x <= x``, accepting
    a braking of their new follower that grows from MOBIL's limit to ``urgent_braking`` [m/s^2]
    along the acceleration lane (forced merging near its end, as drivers do); drivers of lane
    ``lane - 1`` cooperate by following the merger ahead of them as a second leader as long as
    that costs them at most ``yield_braking``, and mergers follow their future leader likewise
    (up to ``urgent_braking``), so that gaps open."""

    lane: int
    merge_x: float
    accel_length: float
    yield_braking: float  # mainline drivers brake up to this [m/s^2] to let a merger in
    urgent_braking: float = 4.5
    yield_lookback_m: float = 50.0  # mergers this far upstream of merge_x are yielded to already

    def braking_accepted(self, x: float, normal: float) -> float:
        progress = min(max((x - self.merge_x) / self.accel_length, 0.0), 1.0)
        return normal + (max(self.urgent_braking, normal) - normal) * progress


class _SpeedZone(NamedTuple):
    """Bottleneck: desired speeds capped inside, approached at a comfortable deceleration."""

    start: float
    end: float
    limit: float

    def cap(self, x: float, v0: float, comfort_min: float) -> float:
        if x >= self.end or v0 <= self.limit:
            return v0
        if x >= self.start:
            return self.limit
        b = max(-comfort_min, 0.5) * 0.5
        return min(v0, math.sqrt(self.limit**2 + 2.0 * b * (self.start - x)))


def _mix64(z: np.ndarray) -> np.ndarray:
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def hashed_normals(key: int, ids: np.ndarray, counter: int) -> np.ndarray:
    """Standard normals, one per id, a pure function of (key, id, counter) (splitmix64 +
    Box-Muller): a vehicle's noise never depends on the others."""
    with np.errstate(over="ignore"):
        base = np.uint64((key + counter * 0x9E3779B97F4A7C15) & _M64)
        z = ids.astype(np.uint64) * np.uint64(0xD1B54A32D192ED03) + base
        a = _mix64(z)
        b = _mix64(z ^ np.uint64(0x5851F42D4C957F2D))
    u1 = ((a >> np.uint64(11)).astype(np.float64) + 0.5) / 9007199254740992.0
    u2 = (b >> np.uint64(11)).astype(np.float64) / 9007199254740992.0
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


class _LaneFlow(NamedTuple):
    """Target density of one lane."""

    lane: int  # highway-env (= world) lane index
    density: float  # [veh/m]
    typical_speed: float  # [m/s]
    mean_gap: float  # [m] bumper to bumper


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


# ------------------------------------------------------------------------------------------
# Backend
# ------------------------------------------------------------------------------------------
class HighwayBackend:
    """`Backend` on highway-env (module docstring). Construct with a validated `Scenario`.

    ``fast_road=False`` uses highway-env's stock `Road` (same results, slower; for checks).
    """

    name = "highway_env"

    def __init__(self, scenario: Scenario, *, fast_road: bool = True):
        self.scenario = scenario
        self.fast_road = fast_road
        s = scenario
        self.n_lanes = s.road.lanes
        self.lane_width = s.road.lane_width_m
        self.geometry = RoadGeometry(s.road.lanes, s.road.lane_width_m)
        self.limits = ego_limits(s)
        self._y_flip = self.n_lanes * self.lane_width  # y_world = _y_flip - y_hw
        self.network = self._build_network()
        self._ramp_rule = None
        if s.road.ramp is not None:
            self._ramp_rule = _RampRule(self.n_lanes, s.road.ramp.merge_x_m, s.road.ramp.accel_lane_length_m,
                                        2.0 * s.traffic.behaviour.lc_cooperative)
        bn = s.road.bottleneck
        self._zone = None if bn is None else _SpeedZone(bn.start_x_m, bn.start_x_m + bn.length_m, bn.speed_limit_mps)
        self._flows = self._lane_flows()
        mix = s.traffic.mix
        self._mix_cdf = np.cumsum([mix.car, mix.truck, mix.motorcycle])
        self._x_lo = -ROAD_RUN_IN_M
        self._x_hi = s.road.length_m + ROAD_RUN_OUT_M
        self._env = None
        self._st: dict | None = None  # everything a branch copies (see branch())
        self._closed = False
        self.env  # build the holder now (headless): fails early if highway-env is broken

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

    def _build_network(self) -> RoadNetwork:
        s, W, n = self.scenario, self.lane_width, self.n_lanes
        net = RoadNetwork()
        c, st, no = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
        x0, x1 = -ROAD_RUN_IN_M, s.road.length_m + ROAD_RUN_OUT_M
        for i in range(n):
            y = (i + 0.5) * W
            lines = (c if i == 0 else st, c if i == n - 1 else no)
            net.add_lane(*NODES, StraightLane([x0, y], [x1, y], width=W, line_types=lines,
                                              speed_limit=s.road.speed_limit_mps))
        if s.road.ramp is not None:
            r = s.road.ramp
            y = (n + 0.5) * W
            start, end = [r.merge_x_m - r.ramp_length_m, y], [r.merge_x_m + r.accel_lane_length_m, y]
            net.add_lane(*NODES, StraightLane(start, end,
                                              width=W, line_types=(st, c), forbidden=True,
                                              speed_limit=s.road.speed_limit_mps))
        return net

    def _mean_driver(self) -> tuple[float, float, float, float]:
        """(time headway [s], min gap [m], desired speed [m/s], length [m]) of the mean driver."""
        mix, beh = self.scenario.traffic.mix, self.scenario.traffic.behaviour
        v0 = self.scenario.road.speed_limit_mps * beh.speed_factor_mean * (1.0 - mix.truck * (1.0 - TRUCK_SPEED_FACTOR))
        length = mix.car * sum(CAR_LENGTH_M) / 2 + mix.truck * sum(TRUCK_LENGTH_M) / 2 + mix.motorcycle * MOTO_LENGTH_M
        return beh.time_headway_s + mix.truck * TRUCK_HEADWAY_EXTRA_S, beh.min_gap_m, v0, length

    def typical_speed(self, demand_vph: float) -> float:
        """Speed [m/s] of steady IDM traffic carrying ``demand_vph`` (module constants above)."""
        T, s0, v0, length = self._mean_driver()
        v = np.linspace(0.0, v0, FD_GRID + 1)[1:-1]
        gap = (s0 + v * T) / np.sqrt(1.0 - (v / v0) ** 4)
        q = v / (gap + length) * 3600.0
        cap = int(np.argmax(q))
        if demand_vph >= q[cap]:
            return float(v[cap])
        free_v, free_q = v[cap:], q[cap:]  # q decreasing with v on the free branch
        return float(np.interp(demand_vph, free_q[::-1], free_v[::-1]))

    def _flow(self, lane: int, demand_vph: float) -> _LaneFlow:
        if demand_vph <= 0:
            return _LaneFlow(lane, 0.0, self.typical_speed(0.0), math.inf)
        v = self.typical_speed(demand_vph)
        T, s0, v0, length = self._mean_driver()
        q = min(demand_vph, v / ((s0 + v * T) / math.sqrt(1.0 - (v / v0) ** 4) + length) * 3600.0)
        k = q / 3600.0 / v
        return _LaneFlow(lane, k, v, 1.0 / k - length)

    def _lane_flows(self) -> list[_LaneFlow]:
        return [self._flow(i, q) for i, q in enumerate(demand_per_lane_vph(self.scenario))]

    def _draw_spec(self, rng: np.random.Generator) -> Spec:
        u = rng.random(6)
        beh = self.scenario.traffic.behaviour
        limit = self.scenario.road.speed_limit_mps
        lo = max(0.3, beh.speed_factor_mean - 2 * beh.speed_factor_dev)
        hi = beh.speed_factor_mean + 2 * beh.speed_factor_dev
        # Normal speed factor (Box-Muller): a fixed count of draws per vehicle, whatever its class.
        z = math.sqrt(-2.0 * math.log(1.0 - u[3])) * math.cos(2.0 * math.pi * u[4])
        factor = min(max(beh.speed_factor_mean + beh.speed_factor_dev * z, lo), hi)
        gap_draw = -math.log(1.0 - u[2] * 0.999999)
        T, s0, a, b = beh.time_headway_s, beh.min_gap_m, beh.accel_mps2, beh.decel_mps2
        cat = int(np.searchsorted(self._mix_cdf, u[0] * self._mix_cdf[-1], side="right"))
        cat = min(cat, 2)
        if cat == Category.TRUCK:
            length = TRUCK_LENGTH_M[0] + (TRUCK_LENGTH_M[1] - TRUCK_LENGTH_M[0]) * u[1]
            return Spec(cat, length, TRUCK_WIDTH_M, T + TRUCK_HEADWAY_EXTRA_S, s0, a * TRUCK_ACCEL_FACTOR,
                        b * TRUCK_DECEL_FACTOR, limit * factor * TRUCK_SPEED_FACTOR, gap_draw)
        if cat == Category.MOTORCYCLE:
            return Spec(cat, MOTO_LENGTH_M, MOTO_WIDTH_M, T, s0, a * MOTO_ACCEL_FACTOR, b, limit * factor, gap_draw)
        length = CAR_LENGTH_M[0] + (CAR_LENGTH_M[1] - CAR_LENGTH_M[0]) * u[1]
        width = CAR_WIDTH_M[0] + (CAR_WIDTH_M[1] - CAR_WIDTH_M[0]) * u[5]
        return Spec(Category.CAR.value, length, width, T, s0, a, b, limit * factor, gap_draw)

    @staticmethod
    def _gap(spec: Spec, speed: float, flow: _LaneFlow, other_required: float = 0.0) -> float:
        g_min = max(spec.required_gap(speed), other_required)
        return g_min + spec.gap_draw * max(flow.mean_gap - g_min, 1.0)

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

    def _window(self, x: float) -> tuple[float, float]:
        return max(x - WINDOW_BACK_M, self._x_lo), min(x + WINDOW_FRONT_M, self._x_hi)

    def _ramp_flow(self) -> _LaneFlow | None:
        r = self.scenario.road.ramp
        if r is None:
            return None
        return self._flow(self.n_lanes, r.demand_vph)

    def _new_vehicle(self, spec: Spec, x: float, lane: int, speed: float) -> TrafficVehicle:
        st = self._st
        road = st["road"]
        v = TrafficVehicle(road, [x, (lane + 0.5) * self.lane_width], 0.0, float(speed),
                           target_lane_index=(*NODES, lane), target_speed=spec.desired_speed)
        v.configure(st["next_vid"], spec, self.scenario.traffic.behaviour, self._ramp_rule, self._zone)
        st["next_vid"] += 1
        road.vehicles.append(v)
        st["static"] = None
        return v

    def _fill_lane(self, flow: _LaneFlow, lo: float, hi: float, rng: np.random.Generator) -> None:
        """Fill [lo, hi] of a lane at its density, back to front, no overlaps, at its typical speed."""
        if flow.density <= 0:
            return
        cursor = lo + rng.random() * min(flow.mean_gap, hi - lo)  # rear bumper of the next one
        prev_required = 0.0
        first = True
        while True:
            spec = self._draw_spec(rng)
            speed = min(flow.typical_speed, spec.desired_speed)
            if not first:
                cursor += self._gap(spec, speed, flow, prev_required)
            if cursor + spec.length > hi:
                break
            self._new_vehicle(spec, cursor + spec.length / 2.0, flow.lane, speed)
            cursor += spec.length
            prev_required = spec.required_gap(speed)
            first = False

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

    def _update_noise(self) -> None:
        sigma = NOISE_ACC_PER_IMPERFECTION * self.scenario.traffic.behaviour.imperfection
        if sigma <= 0:
            return
        st = self._st
        vehicles = st["road"].vehicles
        ids = np.fromiter((v.vid for v in vehicles), np.int64, len(vehicles))
        xi = hashed_normals(st["noise_key"], ids, st["step"])
        phi = math.exp(-STEP_S / NOISE_TAU_S)
        kick = sigma * math.sqrt(1.0 - phi * phi)
        for v, z in zip(vehicles, xi.tolist()):
            if v.vid != 0:
                v.noise = v.noise * phi + kick * z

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

    # -- moving window ------------------------------------------------------------------------
    def _manage_window(self) -> None:
        st = self._st
        road, ego, e = st["road"], st["ego"], st["ego_state"]
        back, front = self._window(e.x_m)
        vehicles = road.vehicles
        keep = [v for v in vehicles if v is ego or back <= v.position[0] <= front]
        if len(keep) != len(vehicles):
            vehicles[:] = keep
            st["static"] = None
        n = len(vehicles)
        x = np.fromiter((v.position[0] for v in vehicles), float, n)
        y = np.fromiter((v.position[1] for v in vehicles), float, n)
        length = np.fromiter((v.LENGTH for v in vehicles), float, n)
        width = np.fromiter((v.WIDTH for v in vehicles), float, n)
        speed = np.fromiter((v.speed for v in vehicles), float, n)
        lane = np.clip(np.floor(y / self.lane_width), 0, self.n_lanes).astype(np.int64)
        target = np.fromiter((v.target_lane_index[2] if v is not ego else e.lane for v in vehicles), np.int64, n)
        heading = np.fromiter((v.heading for v in vehicles), float, n)
        # Lateral half-extent of each footprint (rotated rectangles: long vehicles changing lanes).
        half_w = (width * np.abs(np.cos(heading)) + length * np.abs(np.sin(heading))) / 2.0
        arrays = [x, y, length, half_w, speed, lane, target]
        for flow in self._flows:
            if flow.density > 0:
                self._spawn_at_edges(flow, back, front, e.speed_mps, arrays)
        if self._ramp_rule is not None:
            self._spawn_on_ramp(back, front, arrays)

    def _spawn_at_edges(self, flow: _LaneFlow, back: float, front: float, v_window: float, arrays) -> None:
        st = self._st
        x, y, length, _, speed, lane, _ = arrays
        members = np.flatnonzero(lane == flow.lane)
        for side in ("back", "front"):
            spec = st["pending"][(flow.lane, side)]
            if members.size == 0:
                if (side == "back") != (flow.typical_speed > v_window):
                    continue
                v = min(flow.typical_speed, spec.desired_speed)
                xc = back + spec.length / 2.0 if side == "back" else front - spec.length / 2.0
            elif side == "back":
                r = members[np.argmin(x[members])]
                if speed[r] <= v_window:
                    continue  # traffic drifts out of the back: nothing enters there
                v = min(float(speed[r]), spec.desired_speed)
                xc = x[r] - length[r] / 2.0 - self._gap(spec, v, flow) - spec.length / 2.0
                if xc - spec.length / 2.0 < back:
                    continue
            else:
                f = members[np.argmax(x[members])]
                if speed[f] >= v_window:
                    continue
                v = min(float(speed[f]), spec.desired_speed)
                xc = x[f] + length[f] / 2.0 + self._gap(spec, v, flow) + spec.length / 2.0
                if xc + spec.length / 2.0 > front:
                    continue
            if self._try_spawn(spec, xc, flow.lane, v, arrays):
                st["pending"][(flow.lane, side)] = self._draw_spec(st["rng"])
                members = np.flatnonzero(arrays[5] == flow.lane)
                x, y, length, _, speed, lane, _ = arrays

    def _try_spawn(self, spec: Spec, xc: float, lane: int, v: float, arrays) -> bool:
        """Spawn unless it would come closer than its required gap to anyone it overlaps laterally
        or who is changing into its lane."""
        x, y, length, half_w, speed, lanes, targets = arrays
        yc = (lane + 0.5) * self.lane_width
        band = (np.abs(y - yc) < half_w + spec.width / 2.0 + 0.3) | (targets == lane) | (lanes == lane)
        if band.any():
            gaps = np.abs(x[band] - xc) - (length[band] + spec.length) / 2.0
            if gaps.min() < spec.required_gap(v):
                return False
        self._new_vehicle(spec, xc, lane, v)
        arrays[0] = np.append(x, xc)
        arrays[1] = np.append(y, yc)
        arrays[2] = np.append(length, spec.length)
        arrays[3] = np.append(half_w, spec.width / 2.0)
        arrays[4] = np.append(speed, v)
        arrays[5] = np.append(lanes, lane)
        arrays[6] = np.append(targets, lane)
        return True

    def _spawn_on_ramp(self, back: float, front: float, arrays) -> None:
        """Ramp arrivals (Poisson at demand_vph) enter at the ramp's start, or at the window's back
        edge when that is downstream of it; arrivals while the entry is outside the window are lost."""
        st = self._st
        r = self.scenario.road.ramp
        t = st["step"] * STEP_S
        if r.demand_vph <= 0:
            return
        mean_dt = 3600.0 / r.demand_vph
        while st["ramp_next_t"] <= t:
            spec = st["ramp_pending"]
            x_in = max(r.merge_x_m - r.ramp_length_m, back) + spec.length / 2.0
            if x_in + spec.length / 2.0 > min(front, r.merge_x_m + r.accel_lane_length_m - 10.0):
                st["ramp_next_t"] += mean_dt * float(st["rng"].exponential())
                st["ramp_pending"] = self._draw_spec(st["rng"])
                continue
            x, _, length, _, speed, lanes, _ = arrays
            ahead = np.flatnonzero((lanes == self.n_lanes) & (x >= x_in))
            v = min(0.6 * self.scenario.road.speed_limit_mps, spec.desired_speed)
            if ahead.size:
                v = min(v, float(speed[ahead[np.argmin(x[ahead])]]))
            if not self._try_spawn(spec, x_in, self.n_lanes, v, arrays):
                return  # blocked: the arrival waits for the next step
            st["ramp_next_t"] += mean_dt * float(st["rng"].exponential())
            st["ramp_pending"] = self._draw_spec(st["rng"])

    # -- scene --------------------------------------------------------------------------------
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

    # -- branching ----------------------------------------------------------------------------
    def branch(self) -> "HighwayBackend":
        """An exact, independent copy: the road (vehicles, their drivers, ``road.np_random``),
        the ego, the spawn RNG and the spawn bookkeeping are copied; the lane network (never
        mutated), the last Scene, the ego's state and the drawn specs (immutable) are shared."""
        st = self._st
        if st is None:
            raise RuntimeError("reset() first")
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
        child = object.__new__(HighwayBackend)
        child.__dict__.update(self.__dict__)
        child._st = new
        child._env = None
        child._closed = False
        return child

    @property
    def vehicle_count(self) -> int:
        return len(self._st["road"].vehicles) if self._st is not None else 0

    @property
    def road(self) -> Road:
        return self._st["road"]

    @property
    def ego_vehicle(self) -> EgoVehicle:
        return self._st["ego"]

    @property
    def ego_state(self) -> EgoState:
        """The ego's exact kinematic state (what plans are realised from); None before reset."""
        return self._st["ego_state"] if self._st is not None else None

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
