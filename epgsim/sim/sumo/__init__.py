"""SUMO backend through libsumo: `SumoBackend` implements `epgsim.sim.base.Backend`.

The package, by concept:

- `network`: the SUMO input files generated from a scenario (network by netconvert, vehicle
  types, every vehicle's departure) and the simulation's command line; no libsumo there;
- `backend`: `SumoBackend`, a handle of a simulation in this process's libsumo (one per
  process): reset, the ego's insertion, stepping, exact branching by saved states and
  replayed ego moves, pickling to worker processes, and the closed loop's abilities
  (pruning behind, narrowed tails ahead, snapshots, continuing from a snapshot);
- `reading`: what is read from libsumo after every SUMO step (the pruning grid, the
  candidates of the next Scene) and the Scene itself.

docs/backends.md ("SUMO: ...") holds the measurements these modules cite.
"""

from __future__ import annotations

from epgsim.sim.sumo.backend import SUBSTEPS, SumoBackend, ego_limits
from epgsim.sim.sumo.network import (
    EGO_TYPE,
    SIM_STEP_S,
    TYPE_BY_ID,
    VEHICLE_CLASSES,
    VehicleClass,
    mainline_edges,
    sumo_args,
    write_network,
    write_routes,
)
from epgsim.sim.sumo.reading import CANDIDATE_MARGIN_M, EGO, PRUNE_EVERY, SumoError

__all__ = ["CANDIDATE_MARGIN_M", "EGO", "EGO_TYPE", "PRUNE_EVERY", "SIM_STEP_S", "SUBSTEPS", "TYPE_BY_ID",
           "VEHICLE_CLASSES", "SumoBackend", "SumoError", "VehicleClass", "ego_limits", "mainline_edges", "sumo_args",
           "write_network", "write_routes"]
