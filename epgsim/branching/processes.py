"""Playing SUMO branches in worker processes that reload saved states: `ProcessBranchRunner`.

`epgsim run` and `epgsim compare` on SUMO use neither: their world lives in forked node processes
(`epgsim.branching.nodes.NodeRunner`, same interface), because a reload from a state file restarts the
other vehicles' lane changes under way. The runners here remain for highway-env (deep copies),
for the benchmarks and tests of the reload world, and where ``fork`` is not available.

A branch is a fresh handle from ``backend.branch()`` and the commands of one plan; playing it
gives its Scenes. `BranchRunner` plays branches where it is (highway-env's deep copies, or
SUMO with ``workers <= 1``). `ProcessBranchRunner` sends SUMO branches to worker processes:
libsumo runs one simulation per process, so K branches from one decision point can only run at
the same time in K processes. A SUMO handle at its origin is a state file plus a few settings
(`epgsim.sim.sumo.SumoBackend.__getstate__`), and a full reload from a state file is exact in
any process (docs/backends.md, "SUMO: one simulation per process"), so the worker's futures
are the ones this process would have computed (tested: identical Scenes with 1 and 2 workers).

Both runners have ``submit(handle, commands, snapshot_at=None, narrow_at=None) -> Pending``
(``Pending.result()`` gives the list of Scenes, one per command; the handle is closed;
``Pending.snapshot()`` a handle of the state after ``snapshot_at`` commands, to be `adopt`ed:
how the branch of the chosen plan also moves the closed loop's main line on),
``advance(handle, commands) -> Pending`` (the same, but the handle lives on: it is moved on by
the commands and rebased; the closed loop's steps after its last decision), ``reset(handle,
seed) -> Pending`` (its ``result()`` the first Scene: the warm-up plays in a worker while the
caller loads its predictor), ``submit_group(handles, commands, snapshot_at, narrow_at=None) ->
[Pending]`` (the branches of one decision point together, see below) and ``close()``.
All return at once, so the caller can predict while the branches play.

A group of SUMO branches that start from one state plays in one worker, which reloads that state
once and plays the branches in forked children, one after the other (`_play_forked`). A fork
copies the loaded simulation bit for bit, so a child plays exactly what a reload would have
given (tested against the in-process runner), for about 10 ms (fork, pickling, exit) instead of
a full reload (about 50-65 ms at the default scenario's ~400 vehicles). Without ``os.fork``, the
branches are submitted one by one.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Sequence

from epgsim.branching.forking import collect, fork_call, one_thread_env, sigint_ignored_in_children
from epgsim.branching.runner import BranchRunner, Pending, advance_and_rebase, play
from epgsim.core import EgoCommand, Scene


def _ignore_sigint() -> None:
    """A worker's initializer (where `sigint_ignored_in_children` could not act): a Ctrl-C at
    the terminal reaches the whole process group, and the pool's owner shuts the pool down
    (`ProcessBranchRunner.close`, on its way out): a worker that took it too would die with a
    traceback, idle or not, and break the pool under the jobs still being collected."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _warm() -> None:
    import epgsim.sim.sumo  # noqa: F401  (libsumo's import is the slow part of a worker's start)


def _play_packed(handle, commands: Sequence[EgoCommand], snapshot_at: int | None, narrow_at: int | None = None
                 ) -> tuple[list[Scene], bytes | None]:
    """`play`, with the snapshot pickled (for another process) and closed here."""
    scenes, snap = play(handle, commands, snapshot_at, narrow_at)
    if snap is None:
        return scenes, None
    payload = pickle.dumps(snap)
    snap.close()
    return scenes, payload


def _play_pickled(handle_bytes: bytes, commands: Sequence[EgoCommand], snapshot_at: int | None,
                  narrow_at: int | None = None) -> tuple[list[Scene], bytes | None]:
    return _play_packed(pickle.loads(handle_bytes), commands, snapshot_at, narrow_at)


def _fork_branch(handle, commands: Sequence[EgoCommand], snapshot_at: int | None,
                 narrow_at: int | None = None) -> tuple[int, int]:
    """Play a branch of ``handle``'s loaded simulation in a forked child (`fork_call`)."""
    return fork_call(lambda _w: _play_packed(handle, commands, snapshot_at, narrow_at))


def _play_forked(handle_bytes: bytes, commands: Sequence[Sequence[EgoCommand]],
                 snapshot_at: Sequence[int | None], narrow_at: int | None = None
                 ) -> list[tuple[list[Scene], bytes | None]]:
    """A worker's job: load the branches' common origin once, then play each branch in a forked
    child, one after the other; `_play_pickled`'s result per branch. (Measured: playing a
    group's children side by side, to fill both cores with one group, cost more CPU and no wall
    time in two paired runs: the workers already keep both cores busy, and a dozen SUMO processes
    at once only share the caches.)"""
    handle = pickle.loads(handle_bytes)
    try:
        handle.activate()
        return [collect(*_fork_branch(handle, c, at, narrow_at)) for c, at in zip(commands, snapshot_at)]
    finally:
        handle.close()


def _reset_pickled(handle_bytes: bytes, seed: int) -> tuple[Scene, bytes]:
    handle = pickle.loads(handle_bytes)
    scene = handle.reset(seed)
    payload = pickle.dumps(handle)
    handle.close()
    return scene, payload


def _advance_pickled(handle_bytes: bytes, commands: Sequence[EgoCommand]) -> tuple[list[Scene], bytes]:
    handle = pickle.loads(handle_bytes)
    scenes = advance_and_rebase(handle, commands)
    payload = pickle.dumps(handle)
    handle.close()
    return scenes, payload


class _Adopt:
    """The pending result of an `advance` (its Scenes) or a `reset` (its first Scene) in a
    worker, whose future gives (that result, the pickled handle): adopted on `result`."""

    def __init__(self, handle, future: Future):
        self._handle, self._future, self._done, self._value = handle, future, False, None

    def result(self):
        if not self._done:
            value, payload = self._future.result()
            self._handle.adopt(pickle.loads(payload))
            self._done, self._value = True, value
        return self._value

    def handle(self):
        """The handle that goes on (`reset`'s own)."""
        self.result()
        return self._handle


class _Remote:
    """A branch playing in a worker; its snapshot comes back as a handle of this process.
    ``index``: the future gives a group's results (`_play_forked`), this branch's is that one."""

    def __init__(self, future: Future, index: int | None = None):
        self._future, self._index, self._out = future, index, None

    def _get(self):
        if self._out is None:
            out = self._future.result()
            scenes, payload = out if self._index is None else out[self._index]
            # an unpickled handle never owns the work directory: meant to be `adopt`ed
            self._out = (scenes, None if payload is None else pickle.loads(payload))
        return self._out

    def result(self) -> list[Scene]:
        return self._get()[0]

    def snapshot(self):
        return self._get()[1]


class ProcessBranchRunner(BranchRunner):
    """Plays SUMO branches in ``workers`` spawned processes (started by `start` or the first submit)."""

    def __init__(self, workers: int):
        if workers < 2:
            raise ValueError("ProcessBranchRunner needs at least 2 workers; use BranchRunner")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def submit(self, handle, commands: Sequence[EgoCommand], snapshot_at: int | None = None,
               narrow_at: int | None = None) -> Pending:
        if not handle.forks_live:  # deep copies are cheap: play them here
            return super().submit(handle, commands, snapshot_at, narrow_at)
        payload = pickle.dumps(handle)  # now: the pool pickles its arguments later, in a thread
        handle.close()  # this process's copy; the worker plays (and closes) its own
        return _Remote(self._executor().submit(_play_pickled, payload, list(commands), snapshot_at, narrow_at))

    def submit_group(self, handles: Sequence, commands: Sequence[Sequence[EgoCommand]],
                     snapshot_at: Sequence[int | None], narrow_at: int | None = None) -> list[Pending]:
        origins = {h.origin_file for h in handles}
        if (not hasattr(os, "fork") or len(handles) < 2 or len(origins) != 1 or None in origins
                or not len(handles) == len(commands) == len(snapshot_at)):
            return super().submit_group(handles, commands, snapshot_at, narrow_at)
        payload = pickle.dumps(handles[0])
        for h in handles:  # this process's copies; the worker's children play their own
            h.close()
        # one job: the worker reloads the state once and plays the branches one after the
        # other, each in a forked child (measured: ~8% less CPU per run than splitting a group
        # among the workers, which costs one reload each; the closed loop keeps every worker
        # busy with several groups at once)
        future = self._executor().submit(_play_forked, payload, [list(c) for c in commands], list(snapshot_at),
                                         narrow_at)
        return [_Remote(future, i) for i in range(len(handles))]

    def advance(self, handle, commands: Sequence[EgoCommand]) -> Pending:
        if not handle.forks_live or handle.origin_file is None:
            return super().advance(handle, commands)  # not at its origin: cannot be sent
        return _Adopt(handle, self._executor().submit(_advance_pickled, pickle.dumps(handle), list(commands)))

    def reset(self, handle, seed: int) -> Pending:
        """The reset (the traffic's warm-up) in a worker, while this process goes on (loads the
        predictor); the handle adopts the worker's on ``result()``."""
        if not handle.forks_live:
            return super().reset(handle, seed)
        return _Adopt(handle, self._executor().submit(_reset_pickled, pickle.dumps(handle), seed))

    def start(self) -> None:
        """Spawn the workers now (they import libsumo meanwhile), one thread of numpy's BLAS
        each: the workers fill the cores, and spinning BLAS threads would only steal time."""
        self._executor()

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            with one_thread_env(), sigint_ignored_in_children():
                self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_ignore_sigint)
                # a spawning pool starts a process per submit while none is idle: all now,
                # with the environment above
                for _ in range(self.workers):
                    self._pool.submit(_warm)
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


