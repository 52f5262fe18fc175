"""highway-env backend, the vehicles: the traffic's drivers (`TrafficVehicle`) and epgsim's ego
inside highway-env (`EgoVehicle`), with their sizes, classes and collision recording.

Traffic. `IDMVehicle` subclasses with per-vehicle sizes (``LENGTH``/``WIDTH``/``diagonal`` as
instance attributes), per-vehicle IDM parameters from ``traffic.behaviour`` (`Spec`, drawn in
`epgsim.sim.highway.traffic`), the IDM on bumper gaps (`TrafficVehicle.acceleration`), lateral
dynamics settling in ``behaviour.lane_change_duration_s``, no reversing, a bottleneck speed zone
and ramp merging (`epgsim.sim.highway.road.RampRule`, `SpeedZone`), and a small acceleration
noise (``noise``, set every step by the backend).

Ego. `EgoVehicle` is a plain highway-env `Vehicle` that does not integrate itself: every frame
its pose is set from `epgsim.sim.ego.step_ego` (one call per `STEP_S`, three 1/15 s frames). It
is in ``road.vehicles``, so IDM followers react to it and MOBIL sees it as a driver wanting its
current speed.

Collisions. A pair is reported when highway-env's exact polygon test (separating axes on the
rotated rectangles, run for every pair that its own distance pre-check keeps) first finds the two
footprints intersecting (`_Tracked._is_colliding` records it in ``road.contacts``; the backend
reports each pair once per episode, in the step in which it happens). Contacts with the
end-of-ramp obstacle are not reported (it is not a vehicle). highway-env then marks both
vehicles ``crashed``: traffic vehicles brake to a stop and stay there; the ego does not (it
follows its commands, `epgsim.core.EgoCommand`).
"""

from __future__ import annotations

import copy
import math
from collections import deque
from typing import NamedTuple

import numpy as np
from highway_env import utils as hw_utils
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from epgsim.core import Category
from epgsim.sim.highway.road import RampRule, SpeedZone

#: highway-env's IDM bakes a 5 m centre-to-centre term (two 5 m vehicles) into DISTANCE_WANTED.
HW_BAKED_LENGTH_M = ControlledVehicle.LENGTH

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
_QUARTER_PI = np.pi / 4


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
        shape = getattr(self.road, "shape", None)
        if shape is None or shape(self, dt) is None:
            result = super()._is_colliding(other, dt)
        elif np.linalg.norm(other.position - self.position) > (self.diagonal + other.diagonal) / 2 + self.speed * dt:
            result = (False, False, np.zeros(2))  # highway-env's spherical pre-check, as there
        else:  # highway-env's exact test on the footprints of this frame (`FastRoad.shape`)
            (poly_a, disp_a), (poly_b, disp_b) = shape(self, dt), shape(other, dt)
            result = hw_utils.are_polygons_intersecting(poly_a, poly_b, disp_a, disp_b)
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

    def configure(self, vid: int, spec: Spec, behaviour, ramp: "RampRule | None",
                  zone: "SpeedZone | None") -> "TrafficVehicle":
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
            if getattr(self.road, "fast", False):  # lane_distance_to on a straight lane along +x
                x0 = ego_vehicle.lane.start[0]
                gap = float(front_vehicle.position[0] - x0) - float(ego_vehicle.position[0] - x0) - half
            else:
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
        if projected and ego_vehicle.heading == 0.0 and front_vehicle.heading == 0.0:
            # both along +x: highway-env's dot product below is exactly the speed difference
            dv = float(ego_vehicle.speed * 1.0 - front_vehicle.speed * 1.0)
        elif projected:
            index = getattr(self.road, "_index", None)
            if index is not None:  # during FastRoad.act: velocities and directions once per frame
                velocity, direction = index.motion(ego_vehicle)
                dv = float(np.dot(velocity - index.motion(front_vehicle)[0], direction))
            else:
                dv = float(np.dot(ego_vehicle.velocity - front_vehicle.velocity, ego_vehicle.direction))
        else:
            dv = ego_vehicle.speed - front_vehicle.speed
        v = ego_vehicle.speed
        return d0 + max(0.0, v * p.TIME_WANTED + v * dv / (2.0 * math.sqrt(ab)))

    def act(self, action=None) -> None:
        if getattr(self.road, "fast", False):
            self._idm_act()
        else:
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

    # -- highway-env's IDMVehicle.act, steering and stepping with the same arithmetic, less Python
    # (on a `FastRoad`: straight lanes along +x, where a lane's local coordinates of a position
    # are its differences from the lane's start, exactly as highway-env's dot products give them;
    # NumPy's functions are kept wherever they could round differently from `math`'s).
    def _idm_act(self) -> None:
        """`IDMVehicle.act`: MOBIL, steering to the target lane, IDM in the current (and target) lane."""
        if self.crashed:
            return
        lane = self.road.network.get_lane(self.target_lane_index)
        if float(self.position[0] - lane.start[0]) > lane.length - lane.VEHICLE_LENGTH / 2:
            self.follow_road()  # the end of a lane (highway-env's own test repeated there)
        if self.enable_lane_change:
            self.change_lane_policy()
        steering = min(max(self.steering_control(self.target_lane_index), -self.MAX_STEERING_ANGLE),
                       self.MAX_STEERING_ANGLE)
        front, rear = self.road.neighbour_vehicles(self, self.lane_index)
        acceleration = self.acceleration(ego_vehicle=self, front_vehicle=front, rear_vehicle=rear)
        if self.lane_index != self.target_lane_index:
            front, rear = self.road.neighbour_vehicles(self, self.target_lane_index)
            acceleration = min(acceleration, self.acceleration(ego_vehicle=self, front_vehicle=front,
                                                                rear_vehicle=rear))
        self.action = {"steering": steering,
                       "acceleration": min(max(acceleration, -self.ACC_MAX), self.ACC_MAX)}

    def steering_control(self, target_lane_index) -> float:
        """`ControlledVehicle.steering_control` (the same operations; see `_idm_act`)."""
        if not getattr(self.road, "fast", False):
            return super().steering_control(target_lane_index)
        lane = self.road.network.get_lane(target_lane_index)
        lateral = float(self.position[1] - lane.start[1])
        if lateral == 0.0 and self.heading == 0.0 and lane.heading == 0.0 and self.speed >= 0.0:
            return 0.0  # on the lane's centre line along it: every term below is zero
        speed = hw_utils.not_zero(self.speed)
        heading_command = np.arcsin(min(max(-self.KP_LATERAL * lateral / speed, -1), 1))
        heading_ref = lane.heading + min(max(heading_command, -_QUARTER_PI), _QUARTER_PI)
        heading_rate_command = self.KP_HEADING * hw_utils.wrap_to_pi(heading_ref - self.heading)
        slip_angle = np.arcsin(min(max(self.LENGTH / 2 / speed * heading_rate_command, -1), 1))
        steering_angle = np.arctan(2 * np.tan(slip_angle))
        return float(min(max(steering_angle, -self.MAX_STEERING_ANGLE), self.MAX_STEERING_ANGLE))

    def _yield_to_merger(self, ramp: "RampRule") -> None:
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

    def _slot_in(self, ramp: "RampRule") -> None:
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
        if getattr(self.road, "fast", False):
            self.timer += dt
            self._kinematic_step(dt)
        else:
            super().step(dt)
        if self.speed < 0.0:  # IDM asks for negative speeds when a vehicle stops too close
            self.speed = 0.0

    def _kinematic_step(self, dt: float) -> None:
        """`Vehicle.step` (the bicycle model), the same operations element by element."""
        self.clip_actions()
        steering = self.action["steering"]
        if steering == 0.0 and self.heading == 0.0 and math.copysign(1.0, steering) > 0.0:
            cos_d, sin_d, sin_beta = 1.0, 0.0, 0.0  # beta = +0: the angles below are all zero
        else:
            beta = np.arctan(1 / 2 * np.tan(steering))
            direction = self.heading + beta
            cos_d, sin_d, sin_beta = np.cos(direction), np.sin(direction), np.sin(beta)
        speed = self.speed
        position = self.position
        position[0] += speed * cos_d * dt
        position[1] += speed * sin_d * dt
        if self.impact is not None:
            self.position += self.impact
            self.crashed = True
            self.impact = None
        self.heading += speed * sin_beta / (self.LENGTH / 2) * dt
        self.speed += self.action["acceleration"] * dt
        self.on_state_update()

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
