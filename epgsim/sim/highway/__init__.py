"""highway-env backend: IDM + MOBIL traffic in a moving window around epgsim's ego.

`HighwayBackend` implements `epgsim.sim.base.Backend` on highway-env (gymnasium). The package,
by concept:

- `road`: the lane network (mainline, on-ramp), the frames (highway-env's y grows to the
  right; the world frame's to the left), the ramp and bottleneck rules, and `FastRoad`, a
  highway-env `Road` with the stock results, bit for bit, computed faster;
- `vehicles`: the traffic's drivers (`TrafficVehicle`: IDM on bumper gaps, MOBIL, merging) and
  epgsim's ego inside highway-env (`EgoVehicle`), sizes, classes, collision recording;
- `traffic`: lane demands, drawing vehicles, the moving window and its spawning, ramp arrivals,
  the acceleration noise;
- `scene`: highway-env's vehicles as a `Scene` in the world frame, the step's collisions;
- `backend`: `HighwayBackend` itself: reset, the ego's insertion, stepping, branching by deep
  copy (docs/backends.md, "highway-env: branching by deep copy"), and the closed-loop abilities
  of the protocol (no-ops here: highway-env's world is bounded by its window already).
"""

from __future__ import annotations

from epgsim.sim.highway.backend import FRAME_S, FRAMES_PER_STEP, MAX_WARMUP_S, HighwayBackend, ego_limits
from epgsim.sim.highway.road import (
    NODES,
    ROAD_RUN_IN_M,
    ROAD_RUN_OUT_M,
    WINDOW_BACK_M,
    WINDOW_FRONT_M,
    FastRoad,
    RampRule,
    SpeedZone,
    build_network,
)
from epgsim.sim.highway.traffic import LaneFlow, hashed_normals
from epgsim.sim.highway.vehicles import EgoVehicle, Spec, TrafficVehicle

__all__ = ["FRAMES_PER_STEP", "FRAME_S", "MAX_WARMUP_S", "NODES", "ROAD_RUN_IN_M", "ROAD_RUN_OUT_M", "WINDOW_BACK_M",
           "WINDOW_FRONT_M", "EgoVehicle", "FastRoad", "HighwayBackend", "LaneFlow", "RampRule", "Spec", "SpeedZone",
           "TrafficVehicle", "build_network", "ego_limits", "hashed_normals"]
