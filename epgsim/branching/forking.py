"""Forking a process that holds a live simulation: run a function in a bit-for-bit copy of it.

libsumo runs one simulation per process, and a forked child holds the parent's loaded
simulation exactly, so a branch played in a child is exact (docs/backends.md, "SUMO: branching by fork (node processes)"). Used by the
branch runners (`epgsim.branching`) and by data generation (`epgsim.data.episodes`). Also the
helpers for the lifetimes of such processes: `alive`, `sigint_ignored_in_children`.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import threading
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


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs. A zombie (dead, not yet waited for by its parent) does not:
    a run started by a process that reaps it late (one that reads the run's output to its end
    first, say) would otherwise keep its nodes (`epgsim.branching.nodes`) as long."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: the signal test, which a zombie passes
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True
    return stat[stat.rfind(b")") + 2:][:1] not in (b"Z", b"X")  # the state, after "(name)"


@contextlib.contextmanager
def sigint_ignored_in_children():
    """SIGINT ignored meanwhile, for the processes spawned in it (that their owner closes): a
    spawned process keeps an ignored signal through its exec and Python then installs no
    KeyboardInterrupt handler, so a Ctrl-C at the terminal, which reaches the whole process
    group, prints no traceback from them (while they start up, too). A Ctrl-C within the few
    milliseconds of a start is lost (blocking the signal instead would keep it, but a spawned
    process starts with no signal blocked). Only in the main thread (the only one that may set
    handlers), and only where Python's own handler is set (restored afterwards)."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
