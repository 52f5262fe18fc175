"""Forking a process that holds a live simulation: run a function in a bit-for-bit copy of it.

libsumo runs one simulation per process, and a forked child holds the parent's loaded
simulation exactly, so a branch played in a child is exact (docs/backends.md, "SUMO: branching by fork (node processes)"). Used by the
branch runners (`epgsim.branching`) and by data generation (`epgsim.data.episodes`).
"""

from __future__ import annotations

import contextlib
import os
import pickle
import traceback

_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def one_thread_env():
    """`_ONE_THREAD` in the environment meanwhile (for the processes started in it), then as before."""
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def fork_call(fn, passthrough: tuple[type[BaseException], ...] = ()) -> tuple[int, int]:
    """Run ``fn(w)`` in a forked child of this process (its memory, a loaded simulation
    included, bit for bit): (the child's pid, the pipe its result comes through, for `collect`).
    ``w`` is the pipe's write end: a process the child forks in turn must close it, or the
    reader waits for that one too. The child sends ("ok", result) or ("error", traceback) and
    leaves without any cleanup (``os._exit``: no handle of its copy is closed); exceptions of a
    ``passthrough`` type propagate instead (`epgsim.branching.nodes`: a continuation forked on the way)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        code = 0
        try:
            out = ("ok", fn(w))
        except passthrough:
            raise
        except BaseException:  # noqa: BLE001 - reported to the parent
            out, code = ("error", traceback.format_exc()), 1
        try:
            with os.fdopen(w, "wb") as f:
                pickle.dump(out, f, protocol=pickle.HIGHEST_PROTOCOL)
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def collect(pid: int, r: int):
    """The result that `fork_call`'s child sends through pipe ``r``; waits for the child."""
    try:
        with os.fdopen(r, "rb") as f:
            data = f.read()
    finally:
        os.waitpid(pid, 0)
    if not data:
        raise RuntimeError("a forked branch process died without a result")
    status, value = pickle.loads(data)
    if status != "ok":
        raise RuntimeError(f"a forked branch process failed:\n{value}")
    return value


