"""highway-env backend, the traffic: lane demands, drawing vehicles, the moving window and its
spawning, ramp arrivals and the acceleration noise (`TrafficMixin`, a part of `HighwayBackend`).

Demand. A lane's demand [veh/h] becomes a target density at the speed of steady IDM traffic of
the mean driver carrying it (`TrafficMixin.typical_speed`, `LaneFlow`). Vehicles are drawn
(`TrafficMixin._draw_spec`: class from ``traffic.mix``, size, driver from ``traffic.behaviour``)
with a fixed count of random draws per vehicle. Ramp arrivals are Poisson at ``demand_vph``.

Moving window. Only vehicles within ``[ego_x - WINDOW_BACK_M, ego_x + WINDOW_FRONT_M]`` live
(highway-env's cost grows quadratically with the count): leavers are removed and newcomers
spawned at the edge where traffic enters the window (behind when the rearmost vehicle of a lane
is faster than the ego, ahead when the frontmost is slower), length-aware, at gaps drawn from the
lane's density.

Noise. A small Ornstein-Uhlenbeck acceleration noise scaled by ``behaviour.imperfection``, drawn
from a counter-based hash of (seed, vehicle id, step) (`hashed_normals`) so that one vehicle's
noise never depends on which others exist.

The mixin works on the backend's state ``self._st`` (`epgsim.sim.highway.backend`) and on its
scenario, lane count and width, flows and ramp rule.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from epgsim.core import STEP_S, Category
from epgsim.scenario import demand_per_lane_vph
from epgsim.sim.highway.road import NODES, WINDOW_BACK_M, WINDOW_FRONT_M
from epgsim.sim.highway.vehicles import (
    CAR_LENGTH_M,
    CAR_WIDTH_M,
    MOTO_ACCEL_FACTOR,
    MOTO_LENGTH_M,
    MOTO_WIDTH_M,
    TRUCK_ACCEL_FACTOR,
    TRUCK_DECEL_FACTOR,
    TRUCK_HEADWAY_EXTRA_S,
    TRUCK_LENGTH_M,
    TRUCK_SPEED_FACTOR,
    TRUCK_WIDTH_M,
    Spec,
    TrafficVehicle,
)

#: A lane's typical speed, to turn its demand [veh/h] into a density, is the speed of steady IDM
#: traffic of the mean driver carrying that flow (free branch of the fundamental diagram); a
#: demand above the lane's IDM capacity gives the capacity state (an uncongested road carries at
#: most its capacity; congestion needs a bottleneck, as in SUMO). Defaults: "free" (1,000) ~28 m/s
#: and ~17 vehicles in the window on 5 lanes, "moderate" (2,100) ~17.6 m/s and ~57.
FD_GRID = 4000

NOISE_TAU_S = 2.0  # correlation time of the acceleration noise
NOISE_ACC_PER_IMPERFECTION = 0.4  # [m/s^2] noise std per unit of behaviour.imperfection

_M64 = (1 << 64) - 1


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


class LaneFlow(NamedTuple):
    """Target density of one lane."""

    lane: int  # highway-env (= world) lane index
    density: float  # [veh/m]
    typical_speed: float  # [m/s]
    mean_gap: float  # [m] bumper to bumper


class TrafficMixin:
    """The traffic of `HighwayBackend` (module docstring)."""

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

    def _flow(self, lane: int, demand_vph: float) -> LaneFlow:
        if demand_vph <= 0:
            return LaneFlow(lane, 0.0, self.typical_speed(0.0), math.inf)
        v = self.typical_speed(demand_vph)
        T, s0, v0, length = self._mean_driver()
        q = min(demand_vph, v / ((s0 + v * T) / math.sqrt(1.0 - (v / v0) ** 4) + length) * 3600.0)
        k = q / 3600.0 / v
        return LaneFlow(lane, k, v, 1.0 / k - length)

    def _lane_flows(self) -> list[LaneFlow]:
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
    def _gap(spec: Spec, speed: float, flow: LaneFlow, other_required: float = 0.0) -> float:
        g_min = max(spec.required_gap(speed), other_required)
        return g_min + spec.gap_draw * max(flow.mean_gap - g_min, 1.0)

    def _window(self, x: float) -> tuple[float, float]:
        return max(x - WINDOW_BACK_M, self._x_lo), min(x + WINDOW_FRONT_M, self._x_hi)

    def _ramp_flow(self) -> LaneFlow | None:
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

    def _fill_lane(self, flow: LaneFlow, lo: float, hi: float, rng: np.random.Generator) -> None:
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

    def _spawn_at_edges(self, flow: LaneFlow, back: float, front: float, v_window: float, arrays) -> None:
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
