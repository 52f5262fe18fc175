"""Branches of an in-memory backend (highway-env) played in worker processes, ``workers`` at once.

A backend whose branches are `branch` copies in this process (`Backend.forks_live` False:
highway-env's deep copies) plays them one after the other here. `ForkedCopyRunner` plays the
branches of a decision in up to ``workers`` worker processes instead, while this process
predicts and scores: the state to branch from goes to each worker pickled once, the worker makes
its own exact copies (`Backend.branch`) and plays its share of the plans, and sends back their
Scenes and, for the plans that keep one, the snapshot handle (the state after ``snapshot_at``
steps, where the main line may go on). Pickling restores every number, array and random
generator exactly, so a branch played in a worker gives the Scenes it would give here and the
main line going on from an unpickled snapshot is the one going on from the copy itself (tested:
identical decisions with 1 and 2 workers).

The workers are forked by `reset` (before the predictors are loaded: small processes, cheap to
fork), which also warms the traffic up in the first of them while this process loads the
predictors; its answer is an exact copy of the reset handle. `advance` plays here, as
`BranchRunner` does. A worker ignores SIGINT (this process takes a Ctrl-C and closes them) and
exits when this process is gone (its pipe closes). Systems with ``fork`` only;
`epgsim.branching.make_runner` falls back to `BranchRunner`.
"""

from __future__ import annotations

import os
import pickle
import signal
import traceback
from collections import deque
from multiprocessing import Pipe
from multiprocessing.connection import Connection
from typing import Sequence

from epgsim.branching.runner import BranchRunner, play
from epgsim.core import EgoCommand, Scene


def supported() -> bool:
    return hasattr(os, "fork")


def _serve(conn: Connection, first) -> None:
    """A worker's loop: ``first`` ((handle, seed) or None) is reset and answered first; then each
    job, (pickled handle, [(commands, snapshot_at)], narrow_at), is answered with the list of
    (Scenes, snapshot or None), each plan played on a fresh branch of the handle; None ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    jobs = []
    if first is not None:
        jobs.append(("reset", first))
    while True:
        if not jobs:
            try:
                jobs.append(("play", pickle.loads(conn.recv_bytes())))
            except EOFError:  # the process that started the run is gone
                return
        kind, job = jobs.pop()
        if job is None:
            return
        try:
            if kind == "reset":
                handle, seed = job
                scene = handle.reset(seed)
                out = ("ok", (scene, handle.branch()))
            else:
                state, plans, narrow_at = job
                handle = pickle.loads(state)
                out = ("ok", [play(handle.branch(), c, s, narrow_at) for c, s in plans])
                handle.close()
        except BaseException:  # noqa: BLE001 - reported to the runner
            out = ("error", traceback.format_exc())
        try:
            conn.send_bytes(pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL))
        except (BrokenPipeError, ConnectionResetError):
            return


class _Worker:
    """One worker process; its answers come in the order of its jobs."""

    def __init__(self, first, others: Sequence[Connection] = ()):
        parent, child = Pipe(duplex=True)
        pid = os.fork()
        if pid == 0:
            code = 0
            try:
                for c in (parent, *others):  # only this process may hold the other workers' pipes
                    c.close()
                _serve(child, first)
            except BaseException:  # noqa: BLE001 - a worker never returns into the caller's code
                code = 1
            finally:
                os._exit(code)
        child.close()
        self.pid, self.conn = pid, parent
        self._queue: deque[int] = deque()
        self._answers: dict[int, tuple] = {}
        self._next = 0
        if first is not None:
            self._queue.append(self._take())

    def _take(self) -> int:
        self._next += 1
        return self._next

    def send(self, job: bytes) -> int:
        token = self._take()
        self.conn.send_bytes(job)
        self._queue.append(token)
        return token

    def answer(self, token: int):
        while token not in self._answers:
            if not self._queue:
                raise RuntimeError("no such job of a branch worker")
            try:
                data = self.conn.recv_bytes()
            except EOFError:
                raise RuntimeError("a branch worker process died without a result") from None
            self._answers[self._queue.popleft()] = pickle.loads(data)
        status, value = self._answers.pop(token)
        if status != "ok":
            raise RuntimeError(f"a branch worker failed:\n{value}")
        return value

    def stop(self) -> None:
        """Ask the worker to exit (kill it if answers are still owed); wait for it."""
        try:
            if self._queue:
                os.kill(self.pid, signal.SIGKILL)
            else:
                self.conn.send_bytes(pickle.dumps(None))
        except (OSError, ProcessLookupError):
            pass
        self.conn.close()
        try:
            os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass


class _Job:
    """The answer of one worker job, read once (for all the branches it holds)."""

    def __init__(self, worker: _Worker, token: int):
        self._worker, self._token = worker, token
        self._value, self._done = None, False

    def value(self):
        if not self._done:
            self._value = self._worker.answer(self._token)
            self._done = True
        return self._value


class _Reset:
    """`reset`'s answer: ``result()`` the first Scene, ``handle()`` the handle that goes on (a
    copy of the one reset in the worker)."""

    def __init__(self, job: _Job):
        self._job = job

    def result(self) -> Scene:
        return self._job.value()[0]

    def handle(self):
        return self._job.value()[1]


class _Branch:
    """`Pending` of the ``i``-th branch of a worker job."""

    def __init__(self, job: _Job, i: int):
        self._job, self._i = job, i

    def result(self) -> list[Scene]:
        return self._job.value()[self._i][0]

    def snapshot(self):
        return self._job.value()[self._i][1]


class ForkedCopyRunner(BranchRunner):
    """`BranchRunner` whose groups of branches play in ``workers`` worker processes."""

    def __init__(self, workers: int):
        if workers < 1:
            raise ValueError("workers must be at least 1")
        self.workers = workers
        self._pool: list[_Worker] = []

    def _start(self, first=None) -> None:
        if not self._pool:
            for k in range(self.workers):
                self._pool.append(_Worker(first if k == 0 else None, [w.conn for w in self._pool]))

    def reset(self, handle, seed: int) -> _Reset:
        """``handle.reset(seed)`` in the first worker (the workers start now); ``result()`` its
        first Scene, ``handle()`` an exact copy of the reset handle (``handle`` stays as it was)."""
        if self._pool:
            return super().reset(handle, seed)
        self._start((handle, seed))
        worker = self._pool[0]
        return _Reset(_Job(worker, worker._queue[-1]))

    def submit(self, handle, commands: Sequence[EgoCommand], snapshot_at: int | None = None,
               narrow_at: int | None = None):
        return self.submit_group([handle], [commands], [snapshot_at], narrow_at)[0]

    def submit_group(self, handles: Sequence, commands: Sequence[Sequence[EgoCommand]],
                     snapshot_at: Sequence[int | None], narrow_at: int | None = None) -> list:
        """Branch k plays in worker ``k % n`` (n = min(workers, K)), each from the state of
        ``handles[0]`` (all are fresh branches of one state, `BranchRunner.submit_group`),
        pickled once; the handles here are closed."""
        if not len(handles) == len(commands) == len(snapshot_at):
            raise ValueError("submit_group: one commands list and one snapshot_at per handle")
        try:
            self._start()
            state = pickle.dumps(handles[0], protocol=pickle.HIGHEST_PROTOCOL)
        finally:
            for h in handles:
                h.close()
        n = min(self.workers, len(handles))
        pending: list = [None] * len(handles)
        for j in range(n):
            ks = list(range(j, len(handles), n))
            worker = self._pool[j]
            job = (state, [(commands[k], snapshot_at[k]) for k in ks], narrow_at)
            answer = _Job(worker, worker.send(pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)))
            for i, k in enumerate(ks):
                pending[k] = _Branch(answer, i)
        return pending

    def close(self) -> None:
        pool, self._pool = self._pool, []
        for w in pool:
            w.stop()

