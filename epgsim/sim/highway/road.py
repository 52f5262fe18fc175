"""highway-env backend, the road: the lane network, the drivers' road rules, and `FastRoad`.

Frames. highway-env has x along the road, y growing to the RIGHT and lane 0 leftmost; the
world frame of `epgsim.core` has y growing to the LEFT with 0 at the right edge of the
rightmost mainline lane. Here highway-env lane ``i`` has its centre at ``y_hw = (i + 0.5) W``,
so ``y_world = n_lanes * W - y_hw``, ``heading_world = -heading_hw``, ``vy_world = -vy_hw``,
and the lane numbers of both frames agree (0 leftmost, ``n_lanes`` = on-ramp/acceleration lane).

Road (`build_network`). One highway-env road segment ("a" -> "b") holds the ``n_lanes``
mainline lanes, all ``lane_width_m`` wide, from ``x = -ROAD_RUN_IN_M`` to ``length_m +
ROAD_RUN_OUT_M`` (a run-in and a run-out so that the moving window never leaves the lane
geometry). For ``onramp`` roads the same segment holds lane ``n_lanes`` right of the mainline:
the ramp, modelled as a lane collinear with its acceleration lane (a parallel ramp behind a gore
line), from ``merge_x_m - ramp_length_m`` to ``merge_x_m + accel_lane_length_m``, closed by an
obstacle at its end as in highway-env's merge-v0. Mainline vehicles never enter it
(``forbidden``); ramp vehicles change into the rightmost mainline lane only for ``x >=
merge_x_m``, as soon as that is safe (MOBIL's safety criterion, no incentive needed, the
accepted braking growing towards the lane end), adapting their speed to their future leader,
while mainline drivers yield to them (`RampRule`). One segment keeps highway-env's neighbour
search exact (it does not look across segment boundaries unless told to, and when told to it
maps lanes by index, which would be wrong for a ramp). A bottleneck is a speed zone
(`SpeedZone`).

Speed. `FastRoad` is a highway-env `Road` whose results are those of the stock one, bit for bit
(tested), computed with less Python: neighbour search from per-lane sorted lists built once per
``act()``, a vectorised pre-filter before highway-env's own pairwise collision check, and the
closest-lane lookup of straight parallel lanes in closed form.
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple

import numpy as np
from highway_env.road.lane import AbstractLane, LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.objects import Landmark

from epgsim.scenario import Scenario

#: Only vehicles within [ego_x - WINDOW_BACK_M, ego_x + WINDOW_FRONT_M] live (`epgsim.sim.highway.traffic`).
WINDOW_BACK_M = 150.0
WINDOW_FRONT_M = 200.0
ROAD_RUN_IN_M = WINDOW_BACK_M + 50.0
ROAD_RUN_OUT_M = 3000.0
NODES = ("a", "b")


def build_network(s: Scenario) -> RoadNetwork:
    """The lane network of the scenario's road (module docstring), in highway-env's frame."""
    W, n = s.road.lane_width_m, s.road.lanes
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


class RampRule(NamedTuple):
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



class SpeedZone(NamedTuple):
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



class _NeighbourIndex:
    """Per-lane sorted positions of every road object, valid while positions do not change."""

    __slots__ = ("items", "slot", "x", "y", "lanes", "motions")

    def __init__(self, road: Road):
        self.items = [o for o in road.vehicles + road.objects if not isinstance(o, Landmark)]
        self.slot = {id(o): k for k, o in enumerate(self.items)}
        pos = np.array([o.position for o in self.items], dtype=float).reshape(-1, 2)
        self.x, self.y = pos[:, 0], pos[:, 1]
        self.lanes: dict = {}
        self.motions: dict = {}

    def motion(self, obj):
        """(``obj.velocity``, ``obj.direction``), computed once while the index is valid."""
        entry = self.motions.get(id(obj))
        if entry is None:
            direction = obj.direction
            entry = self.motions[id(obj)] = (obj.speed * direction, direction)
        return entry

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


#: [m] how clearly `_separated` footprints must be apart: far above the rounding of highway-env's
#: own test (about 1e-8 m at positions of a few km), far below anything physical
SEPARATION_MARGIN_M = 1e-4


def _separated(vehicles: list, i: np.ndarray, j: np.ndarray, dt: float) -> np.ndarray:
    """For pairs (i[k], j[k]): whether the footprints of the two vehicles, the first one's swept
    over ``dt`` relative to the second's, are apart along the first one's own lateral or
    longitudinal axis by more than `SEPARATION_MARGIN_M`. Those axes are edge normals that
    highway-env's separating-axis test (``utils.are_polygons_intersecting``) checks, and an axis
    on which both the footprints and the swept ones are apart makes it answer (not intersecting,
    not about to, no translation): ``handle_collisions`` then changes nothing, so such a pair
    need not be checked. A bound, not highway-env's arithmetic: the margin absorbs the rounding.
    Typically the cars side by side in adjacent lanes that the distance pre-check lets through."""
    heading = np.array([v.heading for v in vehicles], dtype=float)
    pos = np.array([v.position for v in vehicles], dtype=float).reshape(-1, 2)
    length = np.array([v.LENGTH for v in vehicles], dtype=float)
    width = np.array([v.WIDTH for v in vehicles], dtype=float)
    step = np.array([v.speed for v in vehicles], dtype=float) * dt
    c, s = np.cos(heading[i]), np.sin(heading[i])
    dx, dy = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1]
    rel = heading[j] - heading[i]
    cr, sr = np.abs(np.cos(rel)), np.abs(np.sin(rel))
    # lateral axis of the first vehicle: its own sweep has no component there
    lat = np.abs(c * dy - s * dx) - width[i] / 2 - (length[j] * sr + width[j] * cr) / 2 - np.abs(step[j] * sr)
    # longitudinal axis of the first vehicle
    lon = (np.abs(c * dx + s * dy) - length[i] / 2 - (length[j] * cr + width[j] * sr) / 2
           - np.abs(step[i]) - np.abs(step[j]))
    return (lat > SEPARATION_MARGIN_M) | (lon > SEPARATION_MARGIN_M)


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
        self._shapes: dict | None = None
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
        # lane_rows[k]: the lanes, in lane_table's order, whose centre line is within 1.5 widths
        # of any y in [k W, (k + 1) W) (W the widest lane; rows beyond the last clipped to it)
        width = max(network.get_lane(entry[0]).width for entry in lanes)
        top = max(entry[2] for entry in lanes)
        self.row_width = float(width)
        self.lane_rows = tuple(tuple(e for e in lanes if k * width - 1.5 * width <= e[2] <= (k + 1) * width + 1.5 * width)
                               for k in range(int(top // width) + 1))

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
        """`RoadNetwork.get_closest_lane_index` for straight lanes along +x, in closed form. Only
        the lanes whose centre line is within 1.5 lane widths of ``position`` (`lane_rows`) can be
        the closest: every other is at least a lane width further (same length and start) and
        loses in highway-env's comparison too; those are compared in highway-env's order."""
        x, y = float(position[0]), float(position[1])
        angle = abs((float(heading) + math.pi) % (2 * math.pi) - math.pi)
        best, best_d = None, math.inf
        rows = self.lane_rows
        k = min(max(int(y // self.row_width), 0), len(rows) - 1)
        for lane_index, sx, sy, length in rows[k]:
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
        if n == 0:
            return
        p = np.array([v.position for v in vehicles], dtype=float).reshape(n, 2)
        diag = np.array([v.diagonal for v in vehicles], dtype=float)
        speed = np.array([v.speed for v in vehicles], dtype=float)
        # Supersets of the pairs that pass highway-env's own pre-check (norm <= reach):
        # handle_collisions() repeats that check, so the outcome is the stock one.
        if n < 2:
            pairs_i = pairs_j = ()
        else:
            dx = p[:, None, 0] - p[None, :, 0]
            dy = p[:, None, 1] - p[None, :, 1]
            reach = (diag[:, None] + diag[None, :]) / 2 + speed[:, None] * dt + 1e-6
            close = np.triu(dx * dx + dy * dy <= reach * reach * (1 + 1e-9), 1)
            pairs_i, pairs_j = np.nonzero(close)
            if pairs_i.size:
                keep = ~_separated(vehicles, pairs_i, pairs_j, dt)
                pairs_i, pairs_j = pairs_i[keep], pairs_j[keep]
            pairs_i, pairs_j = pairs_i.tolist(), pairs_j.tolist()
        self._shapes = {}  # footprints and displacements of this frame (`shape`)
        try:
            if not objects:
                for i, j in zip(pairs_i, pairs_j):
                    vehicles[i].handle_collisions(vehicles[j], dt)
                return
            q = np.array([o.position for o in objects], dtype=float).reshape(-1, 2)
            o_diag = np.array([o.diagonal for o in objects], dtype=float)
            ox = p[:, None, 0] - q[None, :, 0]
            oy = p[:, None, 1] - q[None, :, 1]
            o_reach = (diag[:, None] + o_diag[None, :]) / 2 + speed[:, None] * dt + 1e-6
            near = (ox * ox + oy * oy <= o_reach * o_reach * (1 + 1e-9)).tolist()
            m, k = len(pairs_i), 0
            for i, vehicle in enumerate(vehicles):  # stock order: pairs (i, j > i), then objects
                while k < m and pairs_i[k] == i:
                    vehicle.handle_collisions(vehicles[pairs_j[k]], dt)
                    k += 1
                for other, hit in zip(objects, near[i]):
                    if hit:
                        vehicle.handle_collisions(other, dt)
        finally:
            self._shapes = None

    def shape(self, obj, dt: float):
        """(footprint polygon, displacement in ``dt``) of a road object, as highway-env's
        ``_is_colliding`` computes them (``obj.polygon()``, ``obj.velocity * dt``), once per
        frame: during the collision checks of `step` nothing moves. None outside them."""
        shapes = self._shapes
        if shapes is None:
            return None
        entry = shapes.get(id(obj))
        if entry is None:
            entry = shapes[id(obj)] = (obj.polygon(), obj.velocity * dt)
        return entry
