"""The backend seam: the `Backend` protocol that every traffic simulator implements.

The world frame, `Scene` and `EgoCommand` are defined in `epgsim.core` (re-exported here).
Only the modules under ``epgsim/sim/`` import a simulator. A third backend implements every
member of `Backend` (its constructor: ``Backend(scenario, collisions="all")``); the closed loop
(`epgsim.closedloop`, `epgsim.branching`), data generation (`epgsim.data.episodes`) and the
benchmarks use nothing else, and never ask which backend they have. To add one: implement the
class, name it in `epgsim.sim.BACKENDS`, and add its name to the values of the scenario
schema's ``backend`` field (`epgsim.scenario`). `BACKEND_MEMBERS` lists the members (tests
check both backends against it). Benchmarks of SUMO's own noise (`epgsim bench noise`) also use
`SumoBackend.reseeded`, which is not part of the contract.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

from epgsim.core import CATEGORY_NAMES, KEEP, N_FUTURE, N_HISTORY, STEP_S, Category, EgoCommand, Scene
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry

__all__ = ["BACKEND_MEMBERS", "Backend", "CATEGORY_NAMES", "Category", "EgoCommand", "EgoLimits", "EgoState", "KEEP",
           "N_FUTURE", "N_HISTORY", "RoadGeometry", "STEP_S", "Scene"]


@runtime_checkable
class Backend(Protocol):
    """A traffic simulator behind one interface. A backend object is a *handle* of one
    simulation; distances [m], speeds [m/s], times [s], the world frame of `epgsim.core`.

    Basics: ``reset(seed)`` builds the traffic, warms it up, inserts the ego in the middle of it
    and returns the first Scene (t = 0); ``step(command)`` advances `STEP_S`; ``branch()``
    returns an exact and independent copy of the current state (the same commands played on the
    original and on the copy give identical scenes, bit for bit); ``close()`` frees the
    simulator (idempotent).

    The closed loop (`epgsim.closedloop`) configures its world with `configure_closed_loop`, plays
    each candidate plan on a `branch`, keeps a `snapshot` of a branch after one replanning
    period, narrows the rest of a branch with `drop_far_ahead`, goes on from the chosen plan's
    snapshot with `continue_from` and frees the others with `discard`. Backends that need none
    of this (highway-env) implement those as documented no-ops.
    """

    #: the backend's name in scenarios and reports ("sumo", "highway_env"); never branched on
    name: str
    #: the ego's comfort limits and its IDM (what plans are realised with)
    limits: EgoLimits
    #: Class attribute. True: a branch may be played in a forked child of the process that
    #: holds the live simulation (the child's copy is that simulation bit for bit), and handles
    #: are sent to worker processes (pickled at their `origin_file`) to play there: libsumo, one
    #: simulation per process. False: branches are `branch` copies, played in this process or
    #: pickled to worker processes (highway-env's deep copies, `epgsim.branching.copies`).
    forks_live: bool
    #: Scenes hold at least every vehicle whose centre is within this distance [m] along the
    #: road of the ego's (math.inf: every vehicle the backend simulates). Only what is read:
    #: it changes no motion and may be set at any time (a branch inherits it). A backend may
    #: hold more: highway-env always holds its whole moving window and ignores the value.
    scene_radius_m: float

    #: a directory of this simulation's own files (state files, the closed loop's node sockets),
    #: None for a backend that keeps none (highway-env)
    workdir: Path | None

    @staticmethod
    def warmup_seconds(scenario) -> float:
        """Seconds of traffic that `reset` simulates before the first Scene (the scenario's
        ``traffic.warmup_s``, or less where the backend bounds it)."""

    @property
    def ego_state(self) -> EgoState:
        """The ego's exact kinematic state (plans are realised from it); None before `reset`."""

    @property
    def road_geometry(self) -> RoadGeometry:
        """Lane count and width of the mainline (for plans and lane numbers)."""

    @property
    def origin_file(self) -> Path | None:
        """The saved state this handle's simulation is when nothing was played on it since (a
        fresh `branch` or `snapshot`): such a handle pickles to another process and plays there
        exactly, and handles with the same one are the same simulation. None otherwise, and
        always on backends without saved states (highway-env)."""

    # -- basics ------------------------------------------------------------------------------
    def reset(self, seed: int) -> Scene:
        """Build and warm up the traffic of ``seed`` (deterministic), insert the ego: Scene at t = 0."""

    def step(self, command: EgoCommand) -> Scene:
        """Advance `STEP_S` with the ego following ``command``; the Scene after it."""

    def bare_step(self) -> None:
        """Advance `STEP_S` with nothing of epgsim around the simulator (benchmarks of its bare
        speed and of data generation): no Scene, the ego not commanded."""

    def branch(self) -> "Backend":
        """An exact, independent copy of the present state (module docstring). It may change how
        this handle goes on from here (SUMO: both restart from a state saved now, which is not
        bit for bit going on in memory); `snapshot` leaves it undisturbed."""

    def close(self) -> None:
        """Free the simulation (idempotent)."""

    # -- the closed loop ---------------------------------------------------------------------
    def configure_closed_loop(self, prune_behind_m: float, far_ahead_m: float, scene_radius_m: float) -> None:
        """The closed loop's world (`epgsim.closedloop.run_backend`), set before `reset`: vehicles whose
        front bumper is more than ``prune_behind_m`` behind the ego's centre are taken out (on a
        fixed grid of simulation time: part of the simulated world, inherited by every branch,
        so after `reset` it may only be set again to what it is); `drop_far_ahead` takes out
        those more than ``far_ahead_m`` ahead; Scenes hold ``scene_radius_m`` (`scene_radius_m`).
        math.inf: nothing pruned, nothing dropped, every vehicle. A backend whose world is
        bounded otherwise may ignore all three (highway-env: a no-op)."""

    def drop_far_ahead(self, from_x_m: float) -> int:
        """Take out every vehicle whose front bumper is more than ``far_ahead_m`` (of
        `configure_closed_loop`) ahead of ``from_x_m`` [m], the ego's x at the decision: the
        tail of a branch nobody continues from, narrowed alike on every branch of one state. A
        change of this simulation's world from now on. How many were taken out (highway-env:
        none, 0)."""

    def snapshot(self) -> "Backend":
        """A new handle at the present state that leaves this one undisturbed (bit for bit as
        if no snapshot had been taken): what the closed loop may go on from. SUMO saves a state
        file; highway-env: `branch`."""

    def rebase(self) -> None:
        """Make the present state this handle's starting point (SUMO: saved now; a later
        switch back to the handle reloads it without replaying moves, and the handle can be
        sent to a worker process). Going on from a reload is not bit for bit going on in
        memory, so a world must rebase at the same points on every path. highway-env: nothing."""

    def continue_from(self, snapshot: "Backend", last: bool) -> "Backend":
        """The handle of a closed-loop group that goes on from ``snapshot`` (a `snapshot` of one
        of this handle's branches), which it consumes. ``last``: no other group goes on from
        this handle, which is consumed too (reused or closed); else it stays as it is for the
        others. SUMO: this handle (``last``) or a branch of it `adopt`s the snapshot, so the
        work directory stays with its owners; highway-env: the snapshot itself."""

    def discard(self) -> None:
        """Free a `snapshot` nobody continued from (SUMO deletes its state file too; highway-env:
        `close`)."""

    def go_on_in_memory(self) -> None:
        """Right after `reset`: this handle's world goes on in this process's memory and is
        never reloaded (branches are forks of it, `forks_live`), which keeps what a saved state
        loses (SUMO: the other vehicles' lane changes under way). highway-env: nothing (never
        reloaded anyway)."""

    def activate(self) -> None:
        """Make this handle's simulation ready to step, so that the next step does no loading
        work (SUMO: reload its origin and replay its moves unless it is loaded; benchmarks and
        worker processes call it). highway-env: nothing."""

    def adopt(self, other: "Backend") -> None:
        """Take over the simulation of ``other``: a copy of this handle that a worker process
        played (`epgsim.branching.processes`, only for `forks_live` backends), or a snapshot of
        one of its branches (`continue_from`). This handle keeps its own lifetime bookkeeping
        and `scene_radius_m`; ``other`` may then be closed."""


#: every member of `Backend`: its attributes, properties and methods
BACKEND_MEMBERS: tuple[str, ...] = tuple(sorted(
    set(Backend.__annotations__)
    | {k for k, v in vars(Backend).items() if not k.startswith("_") and (callable(v) or isinstance(v, property))}))
