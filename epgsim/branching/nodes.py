"""Live SUMO simulations that branch by ``fork``, never by saving and reloading a state.

Why: SUMO's state files keep a vehicle's lateral position but not the progress of a lane
change under way (SUMO's continuous lane changing, ``--lanechange.duration``; eclipse-sumo/sumo
#2380). After a reload every vehicle in the middle of a change jumps back towards its lane's
centre and starts the change again (`epgsim bench reload`, default scenario, seeds 101 and
102, 30 s each: with a reload every second 0 of 24 lane switches happened and 189 lateral
moves of more than 0.3 m in one 0.2 s step, against 24 and 0 uninterrupted). A closed loop that reloads at every decision freezes its
traffic's lane changes, and the jump at a branch's first step looks like a lateral speed of
several m/s: a spurious small time to collision on every plan. A forked process is its
parent's simulation bit for bit, lane changes under way included.

A node is a process that holds one simulation in memory and serves jobs on a Unix socket in
the world's work directory:

- ``("advance", commands)``: step through the commands, answer the Scenes and the ego's state;
  the node stays.
- ``("branches", commands per plan, snapshot_at per plan, narrow_at)``: play each plan in a
  forked child, one after the other (`_play_branch`, like `epgsim.branching.play`); a child whose plan keeps a
  snapshot forks, after ``snapshot_at`` steps, a new node of that state (the continuation the
  main line may go on from) before it plays the rest. Answers, per plan, its Scenes and
  (address, ego state) of its continuation node or None; then the node exits (its state lives
  on in the branches' continuations).
- ``("close",)``: exit.

The first node is forked by a "root" process that `NodeRunner.reset` spawns: the root warms the
traffic up, forks the node and then only reaps the processes of its tree (a child subreaper:
the continuation nodes outlive the children that forked them). The tree ends, quietly, when the
process that started the run is gone without closing it (`_root`); it ignores SIGINT (that
process takes a Ctrl-C and closes the tree). In this process a node is a `NodeHandle`;
`NodeRunner` has the interface of `epgsim.branching.BranchRunner` and runs at most ``workers``
jobs at once. Linux only (``prctl``); elsewhere `epgsim.branching.make_runner` falls back to reloads.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import multiprocessing
import os
import pickle
import signal
import socket
import struct
import sys
import traceback
import uuid
from concurrent.futures import Future, ThreadPoolExecutor
from multiprocessing.connection import Client, Connection
from pathlib import Path
from typing import Sequence

from epgsim.branching.forking import alive, collect, fork_call, one_thread_env, sigint_ignored_in_children
from epgsim.branching.runner import BranchRunner
from epgsim.core import EgoCommand, Scene

#: how often [s] an idle node checks that the process which started the run is still there
POLL_S = 2.0
#: the longest wait [s] for a node's answer (a group of branches of the default scenario takes
#: about half a second): a node that hangs, or dies while a descendant holds its connection,
#: becomes an error instead of a run that never ends
JOB_TIMEOUT_S = 300.0
_PR_SET_CHILD_SUBREAPER = 36


def supported() -> bool:
    return sys.platform.startswith("linux") and hasattr(os, "fork")


# -- in the node processes -----------------------------------------------------------------
class _Become(BaseException):
    """Raised in a freshly forked node process: unwind to `_run_node`, which serves from there.
    A continuation is forked deep inside its parent's job (a branch child's play); without the
    unwinding every generation would serve on top of all its ancestors' frames (and their
    Scenes) until Python's recursion limit ends the run."""

    def __init__(self, handle, listener: socket.socket, address: str, owner_pid: int):
        super().__init__()
        self.handle, self.listener, self.address, self.owner_pid = handle, listener, address, owner_pid


def _fork_node(handle, owner_pid: int, close_in_child: Sequence = ()) -> str:
    """Fork a node that serves ``handle``'s simulation (this process's, as it is now); its
    socket address, in this process. In the child, ``close_in_child`` (what it must not hold:
    a pipe end that would keep a reader from its end of file; objects with ``close`` or raw
    descriptors) is closed and `_Become` raised."""
    address = str(Path(handle.workdir) / f"n-{uuid.uuid4().hex[:16]}.sock")
    if len(address.encode()) >= 100:  # beyond AF_UNIX's path limit: Linux's abstract namespace
        address = f"\0epgsim-{uuid.uuid4().hex}"  # (open to every local user: `_serve` checks)
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(address)
    listener.listen(8)
    if os.fork() == 0:
        for x in close_in_child:
            try:
                x.close() if hasattr(x, "close") else os.close(x)
            except OSError:
                pass
        raise _Become(handle, listener, address, owner_pid)
    listener.close()  # the child's copy listens on
    return address


def _run_node(become: _Become) -> None:
    """A node process's top level: serve, and serve again as each continuation forked in a
    job (which unwinds to here, `_Become`); never returns."""
    code = 0
    try:
        while become is not None:
            try:
                _serve(become.handle, become.listener, become.address, become.owner_pid)
                become = None
            except _Become as b:
                become = b
    except (BrokenPipeError, ConnectionResetError, EOFError):  # its client left before the
        code = 1  # answer (the run was interrupted or killed): nobody to tell, the client said why
    except BaseException:  # noqa: BLE001 - a node has nobody to raise to: say it, exit 1
        traceback.print_exc()
        code = 1
    finally:
        os._exit(code)


_PEERCRED = struct.Struct("3i")  # pid, uid, gid of the connecting process


def _serve(handle, listener: socket.socket, address: str, owner_pid: int) -> None:
    me = os.getpid()  # the unwinding of a continuation (another pid) must not unlink this socket
    listener.settimeout(POLL_S)
    try:
        while True:
            try:
                sock, _ = listener.accept()
            except socket.timeout:
                if not alive(owner_pid):
                    return
                continue
            _, uid, _ = _PEERCRED.unpack(sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, _PEERCRED.size))
            if uid != os.getuid():  # jobs are pickles: only this user's processes may send them
                sock.close()
                continue
            sock.setblocking(True)
            conn = Connection(sock.detach())
            try:
                try:
                    job = conn.recv()
                except (EOFError, ConnectionResetError):  # it left before asking: nothing done
                    continue
                if job[0] == "advance":
                    try:
                        out = ("ok", ([handle.step(c) for c in job[1]], handle.ego_state))
                    except Exception:  # noqa: BLE001
                        conn.send(("error", traceback.format_exc()))
                        return  # its simulation may be half-stepped: nobody may go on from it
                    conn.send(out)
                elif job[0] == "branches":
                    conn.send(_branches(handle, *job[1:], owner_pid=owner_pid))
                    return
                else:  # "close" (or anything unknown)
                    conn.send(("ok", None))
                    return
            finally:
                conn.close()
    finally:
        listener.close()
        if os.getpid() == me and not address.startswith("\0"):
            Path(address).unlink(missing_ok=True)


def _branches(handle, commands: Sequence[Sequence[EgoCommand]], snapshot_at: Sequence[int | None],
              narrow_at: int | None, owner_pid: int) -> tuple[str, object]:
    """Play each branch in a forked child, one after the other: ("ok", [(Scenes, (address,
    ego state) or None)]) or ("error", traceback), after closing every continuation made."""
    results: list[tuple[list[Scene], tuple | None]] = []
    try:
        for cmds, at in zip(commands, snapshot_at):
            results.append(collect(*_fork_branch(handle, cmds, at, narrow_at, owner_pid)))
        return "ok", results
    except _Become:
        raise
    except Exception:  # noqa: BLE001 - reported to the caller
        for _, snap in results:
            if snap is not None:
                _close_node(snap[0])
        return "error", traceback.format_exc()


def _play_branch(handle, commands: Sequence[EgoCommand], snapshot_at: int | None, narrow_at: int | None,
                 owner_pid: int, w: int, made: list[str]) -> tuple[list[Scene], tuple | None]:
    """In a branch child: `epgsim.branching.play` on the live simulation, except that the
    snapshot is a forked node (address, ego state; its address also appended to ``made``), and
    that the handle is never closed (this process leaves by ``os._exit``; its continuation goes
    on with it)."""
    scenes, snap = [], None
    x0 = handle.ego_state.x_m
    for i, c in enumerate(commands):
        scenes.append(handle.step(c))
        if snapshot_at == i + 1:
            made.append(_fork_node(handle, owner_pid, close_in_child=(w,)))
            snap = (made[-1], handle.ego_state)
        if narrow_at == i + 1:  # after the snapshot: the continuation has the whole world
            handle.drop_far_ahead(x0)
    return scenes, snap


def _fork_branch(handle, commands, snapshot_at, narrow_at, owner_pid) -> tuple[int, int]:
    """`_play_branch` in a forked child (`epgsim.branching.forking.fork_call`); a continuation it forked
    on the way is closed if the branch then fails, and unwinds past the child's reporting."""

    def play_here(w: int):
        made: list[str] = []
        try:
            return _play_branch(handle, commands, snapshot_at, narrow_at, owner_pid, w, made)
        except _Become:
            raise
        except BaseException:
            for address in made:
                _close_node(address)
            raise

    return fork_call(play_here, passthrough=(_Become,))


def _close_node(address: str) -> None:
    """Ask a node to exit (nothing if it is gone already)."""
    try:
        _job(address, ("close",), timeout_s=4 * POLL_S)
    except (OSError, EOFError, RuntimeError):
        pass


def _root(handle_bytes: bytes, seed: int, conn, owner_pid: int) -> None:
    """The spawned root of a run's process tree: warm the traffic up, fork the first node,
    answer (first Scene, node address, ego state), then reap the tree until it is empty."""
    os.setpgid(0, 0)  # the whole tree in one process group: `NodeRunner.close` can end it
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (the tree's owner takes a Ctrl-C and closes it)
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    address = None
    try:
        handle = pickle.loads(handle_bytes)
        scene = handle.reset(seed)
        handle.go_on_in_memory()  # from the warm-up on: no reload, ever
        address = _fork_node(handle, owner_pid, close_in_child=(conn,))
        conn.send(("ok", (scene, address, handle.ego_state)))
    except _Become as b:  # the first node
        _run_node(b)
    except BaseException:  # noqa: BLE001
        with contextlib.suppress(OSError):  # (nobody waits for it any more: an interrupted run)
            conn.send(("error", traceback.format_exc()))
        if address is not None:  # the answer was not sent: nobody will close the first node
            _close_node(address)
    conn.close()
    # reap the tree (this process is its subreaper) till it is empty; end it, silently, once
    # this process's parent (the run's owner) is gone without closing it
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGCHLD})  # (it forks nothing more)
    while True:
        try:
            while os.waitpid(-1, os.WNOHANG)[0]:
                pass
        except ChildProcessError:
            return
        if os.getppid() != owner_pid:  # reparented: its parent is gone
            os.killpg(0, signal.SIGKILL)  # the tree, this process included
        signal.sigtimedwait({signal.SIGCHLD}, POLL_S / 4)


# -- in this process -----------------------------------------------------------------------
def _job(address: str, job: tuple, timeout_s: float | None = None):
    timeout_s = JOB_TIMEOUT_S if timeout_s is None else timeout_s
    try:
        conn = Client(address, family="AF_UNIX")
    except (FileNotFoundError, ConnectionRefusedError) as e:
        raise RuntimeError(f"the simulation node at {address} is gone ({e.__class__.__name__})") from None
    try:
        conn.send(job)
        if not conn.poll(timeout_s):
            raise RuntimeError(f"the simulation node at {address} gave no answer within {timeout_s:.0f} s")
        status, value = conn.recv()
    except EOFError:
        raise RuntimeError(f"the simulation node at {address} died during a job") from None
    finally:
        conn.close()
    if status != "ok":
        raise RuntimeError(f"a simulation node failed:\n{value}")
    return value


class NodeHandle:
    """A live simulation in a node process. It serves one `NodeRunner.advance` at a time, any
    number of them, then at most one group of branches (`branch` + `NodeRunner.submit_group`),
    after which it is consumed (the branches' continuations carry its state on)."""

    name = "sumo"
    #: the node's Scenes are its world's (`epgsim.closedloop.run_backend`'s): nothing to set here
    scene_radius_m = math.inf

    def __init__(self, address: str, ego_state, world, runner: "NodeRunner"):
        self.address, self._ego, self._world, self._runner = address, ego_state, world, runner
        self.consumed = False
        self._pending: "_Advance | None" = None  # an advance whose result was not taken yet

    def _idle(self) -> None:
        """Jobs of one node are served in the order they connect, so a second job may not
        start before the first one's result is taken (the ego state would be stale)."""
        if self.consumed:
            raise RuntimeError("this simulation node has played its branches already")
        if self._pending is not None:
            raise RuntimeError("this simulation node has an advance under way: take its result() first")

    @property
    def ego_state(self):
        return self._ego

    @property
    def road_geometry(self):
        return self._world.road

    @property
    def limits(self):
        return self._world.limits

    def branch(self) -> "_Ticket":
        """A branch to be played by `NodeRunner.submit_group` with its siblings."""
        self._idle()
        return _Ticket(self)

    def continue_from(self, snapshot: "NodeHandle", last: bool) -> "NodeHandle":
        """`World.continue_from`: a snapshot of a node's branch is a node of its own, so the
        group goes on from it as it is (this node closed when ``last``)."""
        if last:
            self.close()
        return snapshot

    def close(self) -> None:
        if not self.consumed:
            self.consumed = True
            _close_node(self.address)
        self._runner._open.discard(self.address)

    discard = close


class _Ticket:
    """A branch of a `NodeHandle`, before it is played."""

    def __init__(self, parent: NodeHandle):
        self.parent = parent
        self.scene_radius_m = parent.scene_radius_m  # the node's world decides (`NodeHandle`)

    def close(self) -> None:
        pass


class _Advance:
    def __init__(self, handle: NodeHandle, future: Future):
        self._handle, self._future, self._scenes = handle, future, None

    def result(self) -> list[Scene]:
        if self._scenes is None:
            try:
                self._scenes, self._handle._ego = self._future.result()
            finally:
                self._handle._pending = None
        return self._scenes


class _Reset:
    """The warm-up in the spawned root: ``result()`` the first Scene, ``handle()`` the node."""

    def __init__(self, runner: "NodeRunner", world, conn):
        self._runner, self._world, self._conn = runner, world, conn
        self._value = None

    def _get(self):
        if self._value is None:
            try:
                status, value = self._conn.recv()
            except EOFError:
                raise RuntimeError("the simulation's root process died during the warm-up (from a script, start "
                                   "the closed loop under `if __name__ == \"__main__\":`: the root is a spawned "
                                   "process, which imports the main module again)") from None
            finally:  # (interrupted: the root, whose answer fails, closes the first node itself)
                self._conn.close()
            if status != "ok":
                raise RuntimeError(f"the traffic warm-up failed:\n{value}")
            scene, address, ego = value
            self._value = (scene, self._runner._track(NodeHandle(address, ego, self._world, self._runner)))
        return self._value

    def result(self) -> Scene:
        return self._get()[0]

    def handle(self) -> NodeHandle:
        return self._get()[1]


class _Branch:
    """One plan of a group of branches played by a node; its snapshot is a `NodeHandle`."""

    def __init__(self, runner: "NodeRunner", world, future: Future, index: int):
        self._runner, self._world, self._future, self._index = runner, world, future, index
        self._out = None

    def _get(self):
        if self._out is None:
            scenes, snap = self._future.result()[self._index]
            handle = None if snap is None else self._runner._track(NodeHandle(snap[0], snap[1], self._world, self._runner))
            self._out = (scenes, handle)
        return self._out

    def result(self) -> list[Scene]:
        return self._get()[0]

    def snapshot(self) -> NodeHandle | None:
        return self._get()[1]


class NodeRunner(BranchRunner):
    """`epgsim.branching.BranchRunner`'s interface on live nodes (SUMO, Linux): ``reset`` starts a
    run's process tree from a handle never reset (a `SumoBackend` of this process, which keeps
    owning the work directory) and its pending's ``handle()`` is the run's first `NodeHandle`;
    ``advance``, ``submit_group`` take `NodeHandle`s (and their `branch` tickets). At most
    ``workers`` jobs run at once, whichever nodes they go to; results do not depend on it."""

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))
        self._pool: ThreadPoolExecutor | None = None
        self._roots: list = []
        self._resets: list[_Reset] = []
        self._handles: list[NodeHandle] = []
        #: addresses of nodes not closed yet (closed by `close` after an error, say)
        self._open: set[str] = set()

    def _executor(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.workers, thread_name_prefix="epgsim-node")
        return self._pool

    def _track(self, handle: NodeHandle) -> NodeHandle:
        self._handles = [h for h in self._handles if not h.consumed]
        self._handles.append(handle)
        self._open.add(handle.address)
        return handle

    def reset(self, handle, seed: int) -> _Reset:
        ctx = multiprocessing.get_context("spawn")
        ours, theirs = ctx.Pipe(duplex=False)
        with one_thread_env(), sigint_ignored_in_children():  # (till `_root`'s own group)
            process = ctx.Process(target=_root, args=(pickle.dumps(handle), int(seed), theirs, os.getpid()),
                                  daemon=False, name="epgsim-sumo-root")
            process.start()
        theirs.close()
        self._roots.append(process)
        self._resets.append(_Reset(self, handle, ours))
        return self._resets[-1]

    def advance(self, handle, commands: Sequence[EgoCommand]):
        if not isinstance(handle, NodeHandle):
            return super().advance(handle, commands)
        handle._idle()
        handle._pending = _Advance(handle, self._executor().submit(_job, handle.address, ("advance", list(commands))))
        return handle._pending

    def submit(self, handle, commands: Sequence[EgoCommand], snapshot_at: int | None = None,
               narrow_at: int | None = None):
        if not isinstance(handle, _Ticket):
            return super().submit(handle, commands, snapshot_at, narrow_at)
        return self.submit_group([handle], [commands], [snapshot_at], narrow_at)[0]

    def submit_group(self, handles: Sequence, commands: Sequence[Sequence[EgoCommand]],
                     snapshot_at: Sequence[int | None], narrow_at: int | None = None) -> list:
        if not handles or not isinstance(handles[0], _Ticket):
            return super().submit_group(handles, commands, snapshot_at, narrow_at)
        parents = {id(t.parent): t.parent for t in handles}
        if len(parents) != 1 or not len(handles) == len(commands) == len(snapshot_at):
            raise ValueError("submit_group: the branches of one node, one commands list and snapshot_at each")
        parent = next(iter(parents.values()))
        parent._idle()
        parent.consumed = True
        world = parent._world
        future = self._executor().submit(_job, parent.address, ("branches", [list(c) for c in commands],
                                                                list(snapshot_at), narrow_at))
        future.add_done_callback(self._note_continuations)
        # a job cancelled before it started (`close` after an error): its node still waits
        future.add_done_callback(lambda f: _close_node(parent.address) if f.cancelled() else None)
        return [_Branch(self, world, future, i) for i in range(len(handles))]

    def _note_continuations(self, future: Future) -> None:
        if not future.cancelled() and future.exception() is None:
            self._open.update(snap[0] for _, snap in future.result() if snap is not None)

    def close(self) -> None:
        """Wait for the jobs under way, close every node still open, end the process trees."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        for r in self._resets:  # a warm-up nobody waited for (an error meanwhile): its first node
            try:
                r.handle()
            except Exception:  # noqa: BLE001 - it failed (and said so) already
                pass
        self._resets = []
        for h in self._handles:
            h.close()
        self._handles = []
        for address in list(self._open):  # the continuations of branches nobody asked for
            _close_node(address)
        self._open.clear()
        for p in self._roots:
            p.join(timeout=3 * POLL_S)
            if p.is_alive():  # a node that did not answer: end the whole tree
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
                p.join()
        self._roots = []
