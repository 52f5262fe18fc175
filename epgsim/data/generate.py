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
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from epgsim.atomic import write_bytes, write_json
from epgsim.data.executors import EXECUTORS, RAY_EXTRA_MESSAGE, EpisodeFn, run_inprocess, run_pool, run_ray
from epgsim.data.manifest import (
    EPISODE_SEED_RULE,
    MANIFEST_NAME,
    MANIFEST_SCHEMA_VERSION,
    build_manifest,
    content_hash_of,
    episode_seed,
    in_progress_manifest,
    load_manifest,
    read_manifest_raw,
)
from epgsim.data.shards import (
    SHARD_SUFFIX,
    ShardError,
    shard_info,
)
from epgsim.errors import UserError
from epgsim.scenario import Scenario

__all__ = ["MANIFEST_NAME", "content_hash_of", "episode_seed", "generate", "load_manifest", "shard_name"]

SHARDS_DIR = "shards"
LOCK_NAME = ".generate.lock"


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
            have = read_manifest_raw(manifest)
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
        started = in_progress_manifest(scenario, scenario_path, sc_hash, seed, seeds, fn_name,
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
                    done[i] = _entry(scenario, i, s, info.n_windows, info.n_agents, info.content_hash,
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
        results = run_ray(fn, scenario, jobs, workers, ray_address)
    elif workers == 1:
        results = run_inprocess(fn, scenario, jobs)
    else:
        results = run_pool(fn, scenario, jobs, workers)
    try:
        for r in results:
            i, s = r["episode"], r["seed"]
            if r["ok"]:
                write_bytes(out / SHARDS_DIR / shard_name(i), r["data"])
                done[i] = _entry(scenario, i, s, r["windows"], r["agents"], r["shard_hash"], r["counts"])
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
    manifest = build_manifest(scenario, scenario_path, sc_hash, seed, seeds, done, failed, fn_name,
                         executor, workers, resumed, new_windows, wall)
    write_json(out / MANIFEST_NAME, manifest)
    return manifest


def _entry(scenario: Scenario, i: int, s: int, windows: int, agents: int, digest: str, counts: dict) -> dict:
    """One episode of the manifest; of a scenario family, with the values its seed drew
    (``drawn``, by field: part of the content hash, like everything in an entry)."""
    entry = {"episode": i, "seed": s, "shard": f"{SHARDS_DIR}/{shard_name(i)}", "windows": windows,
             "agents": agents, "shard_hash": digest, "_counts": counts}
    if scenario.family:
        from epgsim.data.family import draw_scenario

        entry["drawn"] = draw_scenario(scenario, s)[1]
    return entry
