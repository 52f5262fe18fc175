"""Dataset generation: many episodes of a scenario -> window shards + a manifest.

Layout of a dataset directory ``DIR``::

    DIR/manifest.json                  -- `load_manifest`; written atomically at the start (an
                                          "in progress" manifest) and again at the end
    DIR/shards/episode-000000.npz      -- one shard per episode (`epgsim.data.shards`)
    DIR/.generate.lock                 -- held while a generation runs in DIR

Reproducibility: episode ``i`` always runs with seed `episode_seed(seed, i)`, whatever the
number of workers or the executor, and the episode function is deterministic in
(scenario, seed), so the shards' content hashes -- and the manifest's ``content_hash`` -- do not
depend on how the work was spread. The episode function runs in the workers and returns
windows; the workers encode (compress) the shard, the driver writes it, so the Ray executor
needs no shared file system. Worker processes of the local pool end with their driver (even a
SIGKILLed one): ``prctl(PR_SET_PDEATHSIG)`` on Linux, a watch of the parent pid elsewhere.

Which directories a run writes into (checked before anything is written): a new or empty one;
a dataset of the SAME settings -- scenario (its content hash), base seed, episode function,
episode seed rule -- and at most as many episodes as asked for (more extends it; episode ``i``'s
seed does not depend on the count), which is resumed; a directory of this layout without a
manifest (a run of an older epgsim killed), whose shards must all be of these settings. Anything
else is refused with one message naming the directory and what differs: a dataset of other
settings or of more episodes, a damaged manifest, a directory that holds other files.
``overwrite=True`` (``epgsim generate --overwrite``) replaces a dataset whole: its manifest,
shards and temporary files are removed first; files that are not the dataset's own are never
removed (they stay beside the new dataset).

In progress: the run writes an "in progress" manifest (``"in_progress": true``,
``"complete": false``, no episodes) before its first episode; the final manifest replaces it at
the end. A run killed at any point leaves it, and `load_manifest` (so `open_windows`) refuses
such a directory: "DIR: generation did not finish (rerun the same command to resume ...)".

Resume: on start, every existing shard of a requested episode is read and verified; one whose
meta matches (scenario hash, episode index and seed, episode function) is kept and its episode
skipped. Corrupt or partial shards, mismatching ones of a dataset whose manifest matches, and
leftover temporary files are redone, so a run killed at any point (even SIGKILL) and rerun ends
with the same ``content_hash`` as an uninterrupted run.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
import traceback
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from epgsim.atomic import write_bytes, write_json
from epgsim.data.shards import (
    SHARD_SUFFIX,
    ShardError,
    encode_shard_counted,
    shard_info,
)
from epgsim.errors import UserError
from epgsim.scenario import Scenario
from epgsim.sim.base import CATEGORY_NAMES

MANIFEST_NAME = "manifest.json"
MANIFEST_SCHEMA_VERSION = 1
SHARDS_DIR = "shards"
LOCK_NAME = ".generate.lock"
EXECUTORS = ("local", "ray")
RAY_EXTRA_MESSAGE = "the Ray executor needs the optional extra: pip install 'epgsim[ray]'"
EPISODE_SEED_RULE = ("numpy.random.SeedSequence(seed, spawn_key=(i,)).generate_state(1, uint32)[0]"
                     " & 0x7fffffff")

EpisodeFn = Callable[[Scenario, int], list]


def episode_seed(seed: int, index: int) -> int:
    """Seed of episode ``index`` of a run with base ``seed``: the first 32-bit word of
    ``numpy.random.SeedSequence(seed, spawn_key=(index,))`` (= ``SeedSequence(seed).spawn(n)
    [index]``) masked to 31 bits, so in [0, 2**31 - 1]. Independent streams per episode, and a
    pure function of (seed, index)."""
    if seed < 0 or index < 0:
        raise ValueError(f"seed and index must be >= 0, got {seed}, {index}")
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(index),))
    return int(ss.generate_state(1, np.uint32)[0]) & 0x7FFFFFFF


def shard_name(index: int) -> str:
    return f"episode-{index:06d}{SHARD_SUFFIX}"


def _fn_name(fn: Callable) -> str:
    return f"{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', type(fn).__name__)}"


def _default_episode_fn() -> EpisodeFn:
    from epgsim.data.episodes import run_episode

    return run_episode


def _expected_meta(scenario: Scenario, scenario_hash: str, index: int, seed: int, fn_name: str) -> dict:
    return {
        "scenario": scenario.name,
        "scenario_hash": scenario_hash,
        "episode": index,
        "episode_seed": seed,
        "episode_fn": fn_name,
    }


# --------------------------------------------------------------------------------------------
# one episode (runs in a worker)


def _run_one(episode_fn: EpisodeFn, scenario: Scenario, index: int, seed: int, meta: dict) -> dict:
    """Run one episode and encode its shard; exceptions become a failure record."""
    t0 = time.perf_counter()
    try:
        windows = list(episode_fn(scenario, seed))
        data, digest, counts = encode_shard_counted(windows, meta)
    except Exception as e:  # noqa: BLE001 - a failed episode is reported, the run goes on
        return {"ok": False, "episode": index, "seed": seed,
                "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}
    return {"ok": True, "episode": index, "seed": seed, "data": data, "shard_hash": digest,
            "windows": len(windows), "agents": int(sum(w.n_agents for w in windows)),
            "counts": counts, "episode_s": time.perf_counter() - t0}


_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_PARENT_POLL_S = 0.5


def _worker_init(driver_pid: int | None = None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's business
    if driver_pid is not None:
        _end_with_driver(driver_pid)


def _end_with_driver(driver_pid: int) -> None:
    """End this worker process when its driver ``driver_pid`` (its parent) dies, even by
    SIGKILL: the kernel's parent-death signal on Linux (no thread: the episode function forks
    its branches, and a forked copy of a threaded process may deadlock); elsewhere a daemon
    thread that polls the parent pid. Either way a driver already gone ends the worker now."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            armed = ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
        if armed:
            if os.getppid() != driver_pid:  # died before the signal was armed
                os._exit(1)
            return
    import threading

    def watch() -> None:
        while os.getppid() == driver_pid:
            time.sleep(_PARENT_POLL_S)
        os._exit(1)

    if os.getppid() != driver_pid:
        os._exit(1)
    threading.Thread(target=watch, name="epgsim-driver-watch", daemon=True).start()


# --------------------------------------------------------------------------------------------
# executors: each yields result dicts as episodes finish


def _run_inprocess(fn, scenario, jobs) -> Iterator[dict]:
    for index, seed, meta in jobs:
        yield _run_one(fn, scenario, index, seed, meta)


def _run_pool(fn, scenario, jobs, workers: int) -> Iterator[dict]:
    """A spawn-context process pool; each worker process runs episodes one after another (one
    simulation per process, as libsumo requires). If a worker process dies (a crash in the
    simulator), the episodes it took down are retried one at a time in a fresh pool; the one
    that kills its worker again is reported as failed."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")
    queue = list(jobs)
    suspects: list = []
    for phase_workers, isolate in ((workers, False), (1, True)):
        if isolate:
            queue, suspects = suspects, []
        while queue:
            ex = ProcessPoolExecutor(max_workers=min(phase_workers, len(queue)), mp_context=ctx,
                                     initializer=_worker_init, initargs=(os.getpid(),))
            in_flight: dict = {}
            broken = False
            try:
                while (queue or in_flight) and not broken:
                    while queue and len(in_flight) < phase_workers:
                        try:
                            fut = ex.submit(_run_one, fn, scenario, *queue[0])
                        except BrokenProcessPool:  # broke since the last wait: collect below
                            broken = not in_flight  # idle workers died: just start a new pool
                            break
                        in_flight[fut] = queue.pop(0)
                    if not in_flight:
                        continue
                    done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                    for fut in done:
                        job = in_flight.pop(fut)
                        try:
                            yield fut.result()
                        except BrokenProcessPool:
                            broken = True
                            if isolate:
                                yield {"ok": False, "episode": job[0], "seed": job[1], "traceback": "",
                                       "error": "the worker process died (a crash in the simulator?)"}
                            else:
                                suspects.append(job)
                if broken:  # the other episodes in flight died with the pool
                    for fut, job in in_flight.items():
                        if isolate:
                            queue.insert(0, job)
                        else:
                            suspects.append(job)
                    in_flight = {}
            except BaseException:
                ex.shutdown(wait=False, cancel_futures=True)
                for p in list((getattr(ex, "_processes", None) or {}).values()):
                    p.terminate()
                raise
            ex.shutdown(wait=True)


def _run_ray(fn, scenario, jobs, workers: int, address: str | None) -> Iterator[dict]:
    try:
        import ray
    except ImportError:
        raise UserError(RAY_EXTRA_MESSAGE) from None
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, logging_level="WARNING")
            else:
                # a local instance: its workers import from the driver's path, like a spawn pool
                path = os.pathsep.join(p for p in [os.getcwd(), *sys.path] if p)
                ray.init(num_cpus=workers, include_dashboard=False, logging_level="WARNING",
                         runtime_env={"env_vars": {"PYTHONPATH": path}})
        except (ConnectionError, RuntimeError, ValueError) as e:
            where = f"the Ray cluster at {address}" if address else "a local Ray instance"
            raise UserError(f"cannot start or reach {where}: {e}") from None
        started = True
    try:
        task = ray.remote(num_cpus=1)(_run_one)
        fn_ref, sc_ref = ray.put(fn), ray.put(scenario)
        refs = {task.remote(fn_ref, sc_ref, *job): job for job in jobs}
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    job = refs.pop(ref)
                    try:
                        yield ray.get(ref)
                    except ray.exceptions.RayError as e:
                        msg = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
                        yield {"ok": False, "episode": job[0], "seed": job[1], "traceback": str(e),
                               "error": f"{type(e).__name__}: {msg}"}
        except BaseException:
            for ref in refs:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------
# the run


@contextmanager
def _lock(out_dir: Path):
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    fh = open(out_dir / LOCK_NAME, "a+")
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise UserError(f"{out_dir}: another generation is running in this directory") from None
        yield
    finally:
        fh.close()


def _report(msg: str, bar) -> None:
    if bar is not None and not bar.disable:
        bar.write(msg, file=sys.stderr)
    else:
        print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# the output directory: whose is it?

_SHARD_RE = re.compile(r"episode-[0-9]{6,}" + re.escape(SHARD_SUFFIX))
_SHARD_TMP_RE = re.compile(r"\.episode-[0-9]{6,}" + re.escape(SHARD_SUFFIX) + r"\..+\.tmp")
_MANIFEST_TMP_RE = re.compile(re.escape(f".{MANIFEST_NAME}.") + r".+\.tmp")
REPLACE_HINT = "use another --out, or --overwrite to replace it whole"


def _settings(scenario: Scenario, sc_hash: str, seed: int, episodes: int, fn_name: str) -> dict:
    """What a dataset is made of: a run resumes a dataset only when these agree (at most
    ``episodes_requested`` of the existing one: more episodes extend it)."""
    return {"schema_version": MANIFEST_SCHEMA_VERSION, "scenario": scenario.name,
            "scenario_hash": sc_hash, "base_seed": seed, "episode_seed_rule": EPISODE_SEED_RULE,
            "episode_fn": fn_name, "episodes_requested": episodes}


def _short(h) -> str:
    return h[:12] if isinstance(h, str) else repr(h)


def _differences(have: dict, want: dict) -> list[str]:
    """What makes the dataset of manifest ``have`` another one than a run of ``want``."""
    out = []
    if have.get("schema_version") != want["schema_version"]:
        out.append(f"manifest schema_version {have.get('schema_version')!r} "
                   f"(this epgsim writes {want['schema_version']})")
        return out
    if have.get("scenario_hash") != want["scenario_hash"]:
        if have.get("scenario") == want["scenario"]:
            out.append(f"another version of scenario {want['scenario']!r} (hash "
                       f"{_short(have.get('scenario_hash'))}, not {_short(want['scenario_hash'])})")
        else:
            out.append(f"another scenario ({have.get('scenario')!r}, not {want['scenario']!r})")
    if have.get("base_seed") != want["base_seed"]:
        out.append(f"another base seed ({have.get('base_seed')!r}, not {want['base_seed']})")
    if have.get("episode_fn") != want["episode_fn"]:
        out.append(f"another episode function ({have.get('episode_fn')}, not {want['episode_fn']})")
    if have.get("episode_seed_rule") != want["episode_seed_rule"]:
        out.append(f"another episode seed rule ({have.get('episode_seed_rule')!r})")
    n = have.get("episodes_requested")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        out.append(f"an unknown number of episodes (episodes_requested {n!r})")
    elif n > want["episodes_requested"]:
        out.append(f"{n} episodes (not {want['episodes_requested']}; --episodes {n} or more "
                   f"resumes or extends it)")
    return out


def _foreign_entries(out: Path) -> list[str]:
    """The entries of ``out`` that are not a dataset's own (its manifest, lock, shards and
    temporary files), ``shards/NAME`` for those inside ``shards/``."""
    names = []
    for q in sorted(out.iterdir()):
        n = q.name
        if (n in (MANIFEST_NAME, LOCK_NAME) and q.is_file()) or _MANIFEST_TMP_RE.fullmatch(n):
            continue
        if n == SHARDS_DIR and q.is_dir():
            names += [f"{SHARDS_DIR}/{r.name}" for r in sorted(q.iterdir())
                      if not ((_SHARD_RE.fullmatch(r.name) or _SHARD_TMP_RE.fullmatch(r.name)) and r.is_file())]
            continue
        names.append(n)
    return names


def _check_out_dir(out: Path, want: dict, overwrite: bool) -> bool:
    """Whether a run of ``want`` may write into ``out`` (module docstring); reads only.
    True when ``out`` holds this dataset's manifest (or ``overwrite``): its shards of other
    settings are its own to redo. UserError naming ``out`` and what differs otherwise."""
    if not out.exists():
        return False
    if not out.is_dir():
        raise UserError(f"{out}: exists and is not a directory")
    manifest = out / MANIFEST_NAME
    if manifest.exists() and not manifest.is_file():
        raise UserError(f"{manifest}: is not a file (a dataset directory's manifest); use another --out")
    if manifest.is_file():
        if overwrite:
            return True
        try:
            have = _read_manifest_raw(manifest)
        except UserError as e:
            raise UserError(f"{e}: {REPLACE_HINT}") from None
        diffs = _differences(have, want)
        if diffs:
            raise UserError(f"{out}: a dataset of {' and '.join(diffs)}: {REPLACE_HINT}")
        return True
    foreign = _foreign_entries(out)
    if foreign and not overwrite:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise UserError(f"{out}: not empty and not an epgsim dataset (no {MANIFEST_NAME}; holds "
                        f"{shown}): use another --out, or --overwrite to generate into it "
                        f"(its other files are left alone)")
    return overwrite


def _shard_difference(have: dict, want: dict) -> str:
    if have.get("scenario_hash") != want["scenario_hash"]:
        return (f"another scenario ({have.get('scenario')!r}, hash {_short(have.get('scenario_hash'))}; "
                f"not {want['scenario']!r}, hash {_short(want['scenario_hash'])})")
    if have.get("episode_fn") != want["episode_fn"]:
        return f"another episode function ({have.get('episode_fn')}, not {want['episode_fn']})"
    if have.get("episode") != want["episode"]:
        return f"another episode index ({have.get('episode')!r}, not {want['episode']})"
    if have.get("episode_seed") != want["episode_seed"]:
        return f"another base seed (episode seed {have.get('episode_seed')!r}, not {want['episode_seed']})"
    return "another meta"


def _remove_temporaries(out: Path) -> None:
    """What interrupted atomic writes left: ``shards/.episode-*.npz.*.tmp``, ``.manifest.json.*.tmp``."""
    shards = out / SHARDS_DIR
    for q in shards.glob(".episode-*.tmp") if shards.is_dir() else ():
        if _SHARD_TMP_RE.fullmatch(q.name) and q.is_file():
            q.unlink(missing_ok=True)
    for q in out.glob(f".{MANIFEST_NAME}.*.tmp"):
        if _MANIFEST_TMP_RE.fullmatch(q.name) and q.is_file():
            q.unlink(missing_ok=True)


def _remove_dataset(out: Path) -> None:
    """The dataset's own shards and temporary files; nothing else (the manifest has been
    replaced by an in-progress one already, the lock is held)."""
    shards = out / SHARDS_DIR
    if shards.is_dir():
        for q in shards.iterdir():
            if (_SHARD_RE.fullmatch(q.name) or _SHARD_TMP_RE.fullmatch(q.name)) and q.is_file():
                q.unlink(missing_ok=True)
    _remove_temporaries(out)


def _in_progress_manifest(scenario, scenario_path, sc_hash, seed, seeds, fn_name, executor,
                          workers) -> dict:
    """The manifest a run writes before its first episode: what is being made, no episodes."""
    return {
        "schema_version": MANIFEST_SCHEMA_VERSION,
        "in_progress": True,
        "complete": False,
        "scenario": scenario.name,
        "scenario_hash": sc_hash,
        "scenario_path": str(scenario_path),
        "backend": scenario.backend,
        "base_seed": seed,
        "episode_seed_rule": EPISODE_SEED_RULE,
        "episodes_requested": len(seeds),
        "episode_seeds": seeds,
        "episode_fn": fn_name,
        "episodes": [],
        "failed": [],
        "content_hash": "",
        "executor": executor,
        "workers": workers,
    }


# --------------------------------------------------------------------------------------------
# the run


def generate(scenario: Scenario, scenario_path: str, out_dir: str | os.PathLike, episodes: int,
             seed: int, workers: int = 1, executor: str = "local", ray_address: str | None = None,
             progress: bool = True, episode_fn: EpisodeFn | None = None,
             overwrite: bool = False) -> dict:
    """Run ``episodes`` episodes of ``scenario`` and write their windows to ``out_dir``
    (module docstring for the layout, resume, and which directories it writes into). Returns
    the manifest (also written to ``out_dir/manifest.json``).

    ``episode_fn(scenario, seed) -> list[Window]`` defaults to
    `epgsim.data.episodes.run_episode`; it must be importable by the workers (a module-level
    function). ``executor="local"``: ``workers`` spawn processes (``workers=1`` runs in this
    process). ``executor="ray"``: Ray tasks on the cluster at ``ray_address``, or on a local
    instance with ``workers`` CPUs. A failing episode is reported on stderr and listed under
    ``"failed"`` in the manifest; the others go on (rerun to retry it). ``overwrite``: replace
    a dataset of other settings (or generate into a directory with other files) instead of
    refusing; only the dataset's own manifest, shards and temporary files are removed.
    """
    if executor not in EXECUTORS:
        raise UserError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if episodes < 1:
        raise UserError(f"episodes must be >= 1, got {episodes}")
    if workers < 1:
        raise UserError(f"workers must be >= 1, got {workers}")
    if not 0 <= seed <= 2**32 - 1:
        raise UserError(f"seed must be in [0, 2**32 - 1], got {seed}")
    if executor == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise UserError(RAY_EXTRA_MESSAGE) from None
    fn = episode_fn if episode_fn is not None else _default_episode_fn()
    fn_name = _fn_name(fn)
    if executor == "ray" or workers > 1:
        import pickle

        try:
            pickle.loads(pickle.dumps(fn))
        except Exception as e:  # noqa: BLE001
            raise UserError(f"episode function {fn_name} cannot be sent to worker processes "
                            f"(it must be a module-level function): {e}") from None
    out = Path(out_dir)
    sc_hash = scenario.content_hash()
    want = _settings(scenario, sc_hash, seed, episodes, fn_name)
    _check_out_dir(out, want, overwrite)  # before anything is written
    shards = out / SHARDS_DIR
    try:
        shards.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"{out}: cannot create the output directory: {e.strerror or e}") from None

    with _lock(out):
        ours = _check_out_dir(out, want, overwrite)  # again: it may have changed before the lock
        seeds = [episode_seed(seed, i) for i in range(episodes)]
        started = _in_progress_manifest(scenario, scenario_path, sc_hash, seed, seeds, fn_name,
                                        executor, workers)
        if overwrite:
            write_json(out / MANIFEST_NAME, started)  # the old manifest goes first, then its shards
            _remove_dataset(out)
        return _generate_locked(scenario, scenario_path, out, seeds, seed, workers, executor,
                                ray_address, progress, fn, fn_name, sc_hash, ours, started)


def _generate_locked(scenario, scenario_path, out: Path, seeds: list[int], seed: int, workers: int,
                     executor: str, ray_address, progress: bool, fn, fn_name: str, sc_hash: str,
                     ours: bool, started: dict) -> dict:
    from tqdm import tqdm

    t0 = time.perf_counter()
    episodes = len(seeds)
    done: dict[int, dict] = {}
    jobs = []
    for i, s in enumerate(seeds):
        meta = _expected_meta(scenario, sc_hash, i, s, fn_name)
        path = out / SHARDS_DIR / shard_name(i)
        if path.exists():
            why = None
            try:
                info = shard_info(path)
            except ShardError as e:
                why = str(e)
            else:
                if info.meta != meta:
                    if not ours:  # no manifest says this directory is this dataset
                        raise UserError(f"{out}: holds shards of another dataset and no {MANIFEST_NAME} "
                                        f"({SHARDS_DIR}/{path.name}: {_shard_difference(info.meta, meta)}): "
                                        f"{REPLACE_HINT}")
                    why = f"{path}: made for another scenario, seed or episode function"
                else:
                    done[i] = _entry(i, s, info.n_windows, info.n_agents, info.content_hash,
                                     {"agents_by_category": info.agents_by_category,
                                      "windows_by_ego_category": info.windows_by_ego_category,
                                      "windows_by_kind": info.windows_by_kind})
            if why is not None:
                _report(f"redoing episode {i}: {why}", None)
        if i not in done:
            jobs.append((i, s, meta))
    # from here on the directory says a generation is under way until the final manifest
    write_json(out / MANIFEST_NAME, started)
    _remove_temporaries(out)
    resumed = len(done)

    bar = tqdm(total=episodes, initial=resumed, unit="ep", desc=f"generate {scenario.name}",
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    failed: dict[int, dict] = {}
    new_windows = 0
    total_windows = sum(e["windows"] for e in done.values())
    if not jobs:
        results: Iterator[dict] = iter(())
    elif executor == "ray":
        results = _run_ray(fn, scenario, jobs, workers, ray_address)
    elif workers == 1:
        results = _run_inprocess(fn, scenario, jobs)
    else:
        results = _run_pool(fn, scenario, jobs, workers)
    try:
        for r in results:
            i, s = r["episode"], r["seed"]
            if r["ok"]:
                write_bytes(out / SHARDS_DIR / shard_name(i), r["data"])
                done[i] = _entry(i, s, r["windows"], r["agents"], r["shard_hash"], r["counts"])
                new_windows += r["windows"]
                total_windows += r["windows"]
            else:
                failed[i] = {"episode": i, "seed": s, "error": r["error"], "traceback": r["traceback"]}
                _report(f"episode {i} (seed {s}) failed: {r['error']}", bar)
            elapsed = time.perf_counter() - t0
            bar.set_postfix({"windows": total_windows,
                             "win/s": f"{new_windows / elapsed:.1f}" if elapsed > 0 else "-",
                             "failed": len(failed)}, refresh=False)
            bar.update(1)
    finally:
        bar.close()

    wall = time.perf_counter() - t0
    manifest = _manifest(scenario, scenario_path, sc_hash, seed, seeds, done, failed, fn_name,
                         executor, workers, resumed, new_windows, wall)
    write_json(out / MANIFEST_NAME, manifest)
    return manifest


def _entry(i: int, s: int, windows: int, agents: int, digest: str, counts: dict) -> dict:
    return {"episode": i, "seed": s, "shard": f"{SHARDS_DIR}/{shard_name(i)}", "windows": windows,
            "agents": agents, "shard_hash": digest, "_counts": counts}


def content_hash_of(episodes: list[dict]) -> str:
    """sha256 over ``"{episode}:{shard_hash}\\n"`` of the successful episodes in episode order."""
    import hashlib

    h = hashlib.sha256()
    for e in sorted(episodes, key=lambda e: e["episode"]):
        h.update(f"{e['episode']}:{e['shard_hash']}\n".encode())
    return h.hexdigest()


def _cat_name(code: int) -> str:
    return CATEGORY_NAMES[code] if 0 <= code < len(CATEGORY_NAMES) else f"category_{code}"


def _manifest(scenario, scenario_path, sc_hash, seed, seeds, done, failed, fn_name, executor,
              workers, resumed, new_windows, wall) -> dict:
    from epgsim.data.windows import WINDOW_KINDS

    agents = {n: 0 for n in CATEGORY_NAMES}
    egos = {n: 0 for n in CATEGORY_NAMES}
    kinds = {k: 0 for k in WINDOW_KINDS}
    entries = []
    for i in sorted(done):
        e = dict(done[i])
        c = e.pop("_counts")
        for code, n in c["agents_by_category"].items():
            agents[_cat_name(int(code))] = agents.get(_cat_name(int(code)), 0) + n
        for code, n in c["windows_by_ego_category"].items():
            egos[_cat_name(int(code))] = egos.get(_cat_name(int(code)), 0) + n
        for k, n in c["windows_by_kind"].items():
            kinds[k] = kinds.get(k, 0) + n
        entries.append(e)
    total = sum(e["windows"] for e in entries)
    return {
        "schema_version": MANIFEST_SCHEMA_VERSION,
        "scenario": scenario.name,
        "scenario_hash": sc_hash,
        "scenario_path": str(scenario_path),
        "backend": scenario.backend,
        "base_seed": seed,
        "episode_seed_rule": EPISODE_SEED_RULE,
        "episodes_requested": len(seeds),
        "episode_seeds": seeds,
        "episode_fn": fn_name,
        "episodes": entries,
        "failed": [failed[i] for i in sorted(failed)],
        "complete": not failed and len(entries) == len(seeds),
        "total_windows": total,
        "total_agents": sum(e["agents"] for e in entries),
        "counts": {
            "agents_by_category": agents,
            "windows_by_ego_category": egos,
            "windows_by_kind": kinds,
        },
        "content_hash": content_hash_of(entries),
        # not part of content_hash:
        "executor": executor,
        "workers": workers,
        "episodes_resumed": resumed,
        "windows_this_run": new_windows,
        "wall_s": round(wall, 3),
        "windows_per_s": round(new_windows / wall, 3) if wall > 0 else None,
    }


class _ManifestEntry(BaseModel):
    """What readers use of one episode of a manifest (the rest is information)."""

    model_config = ConfigDict(extra="allow", strict=True)

    episode: int = Field(ge=0)
    shard: str = Field(pattern=r"^shards/episode-[0-9]{6}\.npz$")  # inside the dataset, never ../ or absolute
    shard_hash: str = Field(min_length=1)
    windows: int = Field(ge=0)


class _Manifest(BaseModel):
    model_config = ConfigDict(extra="allow", strict=True)

    schema_version: int
    episodes: list[_ManifestEntry]
    content_hash: str
    scenario_hash: str
    failed: list


def _read_manifest_raw(p: Path) -> dict:
    """manifest.json ``p`` as standard JSON without duplicate keys, a dict with a
    schema_version; nothing else checked (`_check_out_dir` compares it, `load_manifest`
    validates it)."""
    from epgsim.inputs import InputError, load_json

    try:
        data = load_json(p, max_bytes=256 << 20)
    except InputError as e:
        raise UserError(f"{p}: not a valid manifest ({e.message})") from None
    if not isinstance(data, dict) or "schema_version" not in data:
        raise UserError(f"{p}: not an epgsim dataset manifest (no schema_version)")
    return data


def load_manifest(path: str | os.PathLike) -> dict:
    """The manifest of a generated dataset: ``path`` is the dataset directory or its
    manifest.json. Read through `epgsim.inputs.load_json` (standard JSON, no duplicate keys) and
    checked: what readers use has its type, and every shard path lies inside the dataset
    (``shards/episode-NNNNNN.npz``). UserError naming the file and the field otherwise, and
    "DIR: generation did not finish (...)" for the manifest of a generation still running or
    interrupted (module docstring)."""
    from pydantic import ValidationError

    from epgsim.scenario import format_validation_error

    p = Path(path)
    if p.is_dir():
        p = p / MANIFEST_NAME
    if not p.exists():
        raise UserError(f"{p}: no dataset manifest (run `epgsim generate` first)")
    data = _read_manifest_raw(p)
    if data["schema_version"] != MANIFEST_SCHEMA_VERSION:
        raise UserError(f"{p}: manifest schema_version {data['schema_version']!r}; this epgsim reads "
                        f"{MANIFEST_SCHEMA_VERSION}")
    if data.get("in_progress") is True:
        raise UserError(f"{p.parent}: generation did not finish (rerun the same command to resume: "
                        f"{data.get('episodes_requested')!r} episodes of {data.get('scenario_path')!r}, "
                        f"base seed {data.get('base_seed')!r}; or it is still running)")
    try:
        _Manifest.model_validate(data)
    except ValidationError as e:
        raise UserError("\n".join(f"{p}: {format_validation_error(err)}" for err in e.errors()[:5])) from None
    return data
