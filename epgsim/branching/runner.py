"""Playing a branch where it is: `play`, `snapshot` and `BranchRunner`, the runner interface.

A branch is a fresh handle from ``backend.branch()`` and the commands of one plan; playing it
gives its Scenes. Every runner has ``submit(handle, commands, snapshot_at=None, narrow_at=None)
-> Pending`` (``Pending.result()`` gives the list of Scenes, one per command; the handle is
closed; ``Pending.snapshot()`` a handle of the state after ``snapshot_at`` commands: how the
branch of the chosen plan also moves the closed loop's main line on), ``advance(handle,
commands) -> Pending`` (the same, but the handle lives on: it is moved on by the commands and
rebased; the closed loop's steps after its last decision), ``reset(handle, seed) -> Pending``
(its ``result()`` the first Scene), ``submit_group(handles, commands, snapshot_at,
narrow_at=None) -> [Pending]`` (the branches of one decision point together) and ``close()``.
All return at once, so the caller can predict while the branches play.
"""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

from epgsim.core import EgoCommand, Scene
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry


@runtime_checkable
class World(Protocol):
    """What the closed loop (`epgsim.closedloop`) uses of the handle it plays from: a
    `epgsim.sim.base.Backend` (which has all of it), or a live simulation in a node process
    (`epgsim.branching.nodes.NodeHandle`, SUMO's `epgsim run`). It is stepped only through a
    runner (``runner.advance``, ``runner.submit_group``), never directly."""

    @property
    def ego_state(self) -> EgoState:
        """The ego's exact kinematic state at the handle's present (plans are realised from it)."""

    @property
    def road_geometry(self) -> RoadGeometry: ...

    @property
    def limits(self) -> EgoLimits: ...

    #: Scenes of the branches hold at least the vehicles within this distance [m] of the ego
    scene_radius_m: float

    def branch(self):
        """A branch of the present state, to be played by the runner with its siblings; it
        inherits `scene_radius_m`."""

    def continue_from(self, snapshot: "World", last: bool) -> "World":
        """The handle a closed-loop group goes on from: ``snapshot`` (of one of this handle's
        branches), taken over; ``last``: no other group goes on from this handle."""

    def discard(self) -> None:
        """Free a snapshot nobody continued from."""

    def close(self) -> None:
        """Free the handle (idempotent)."""


class Pending(Protocol):
    def result(self) -> list[Scene]: ...

    def snapshot(self): ...  # `submit` only: the handle after ``snapshot_at`` commands, or None


def play(handle, commands: Sequence[EgoCommand], snapshot_at: int | None = None,
         narrow_at: int | None = None) -> tuple[list[Scene], object]:
    """Step ``handle`` through ``commands`` and close it: its Scenes, and (``snapshot_at`` =
    n) a handle of its state after n commands (`snapshot`), else None.

    ``narrow_at`` = m: after m commands (and after the snapshot), the handle takes out the
    vehicles far ahead of where the ego was at the start (`Backend.drop_far_ahead`; a no-op on
    backends without far traffic to drop): the rest of the branch is a tail nobody continues from, and every branch
    of one state narrows at the same step to the same place, so their worlds stay alike."""
    scenes, snap = [], None
    try:
        x0 = handle.ego_state.x_m if narrow_at is not None else None
        for i, c in enumerate(commands):
            scenes.append(handle.step(c))
            if snapshot_at == i + 1:
                snap = snapshot(handle)
            if x0 is not None and narrow_at == i + 1:
                handle.drop_far_ahead(x0)
        return scenes, snap
    finally:
        handle.close()


def snapshot(handle):
    """A new handle at ``handle``'s present state that leaves ``handle`` undisturbed."""
    return handle.snapshot()


def advance_and_rebase(handle, commands: Sequence[EgoCommand]) -> list[Scene]:
    """Step ``handle`` through ``commands`` (it lives on) and make its state its origin
    (`Backend.rebase`): the runners' ``advance``. Its Scenes."""
    scenes = [handle.step(c) for c in commands]
    handle.rebase()
    return scenes


class _Done:
    def __init__(self, scenes: list[Scene], snap=None, handle=None):
        self._scenes, self._snap, self._handle = scenes, snap, handle

    def handle(self):
        """`reset`: the handle that goes on (the one reset)."""
        return self._handle

    def result(self) -> list[Scene]:
        return self._scenes

    def snapshot(self):
        """The handle of the state after ``snapshot_at`` commands (None if not asked for)."""
        return self._snap


class BranchRunner:
    """Plays each branch when it is submitted, in this process."""

    workers = 1

    def submit(self, handle, commands: Sequence[EgoCommand], snapshot_at: int | None = None,
               narrow_at: int | None = None) -> Pending:
        return _Done(*play(handle, commands, snapshot_at, narrow_at))

    def submit_group(self, handles: Sequence, commands: Sequence[Sequence[EgoCommand]],
                     snapshot_at: Sequence[int | None], narrow_at: int | None = None) -> list[Pending]:
        """`submit` for each (handle, commands, snapshot_at); the handles are fresh branches of
        one handle (one state), which lets a runner play them together; all narrow (`play`)
        at ``narrow_at``."""
        if not len(handles) == len(commands) == len(snapshot_at):
            raise ValueError("submit_group: one commands list and one snapshot_at per handle")
        return [self.submit(h, c, s, narrow_at) for h, c, s in zip(handles, commands, snapshot_at)]

    def advance(self, handle, commands: Sequence[EgoCommand]) -> Pending:
        return _Done(advance_and_rebase(handle, commands))

    def reset(self, handle, seed: int) -> Pending:
        """``handle.reset(seed)``; ``result()`` is its first Scene (the handle is then reset)."""
        return _Done(handle.reset(seed), handle=handle)

    def start(self) -> None:
        """Get ready (worker processes start in the background)."""

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


