"""The manifest of a generated dataset (``DIR/manifest.json``): how it is built, its content hash, and how it is read.

`load_manifest` reads it through `epgsim.inputs.load_json` (standard JSON, no duplicate keys)
and checks what readers use; the episode seed rule it records is `episode_seed`.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from epgsim.core import CATEGORY_NAMES
from epgsim.errors import UserError

MANIFEST_NAME = "manifest.json"
MANIFEST_SCHEMA_VERSION = 1
EPISODE_SEED_RULE = ("numpy.random.SeedSequence(seed, spawn_key=(i,)).generate_state(1, uint32)[0]"
                     " & 0x7fffffff")


def episode_seed(seed: int, index: int) -> int:
    """Seed of episode ``index`` of a run with base ``seed``: the first 32-bit word of
    ``numpy.random.SeedSequence(seed, spawn_key=(index,))`` (= ``SeedSequence(seed).spawn(n)
    [index]``) masked to 31 bits, so in [0, 2**31 - 1]. Independent streams per episode, and a
    pure function of (seed, index)."""
    if seed < 0 or index < 0:
        raise ValueError(f"seed and index must be >= 0, got {seed}, {index}")
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(index),))
    return int(ss.generate_state(1, np.uint32)[0]) & 0x7FFFFFFF


def content_hash_of(episodes: list[dict]) -> str:
    """sha256 over ``"{episode}:{shard_hash}\\n"`` of the successful episodes in episode order."""
    import hashlib

    h = hashlib.sha256()
    for e in sorted(episodes, key=lambda e: e["episode"]):
        h.update(f"{e['episode']}:{e['shard_hash']}\n".encode())
    return h.hexdigest()


def _cat_name(code: int) -> str:
    return CATEGORY_NAMES[code] if 0 <= code < len(CATEGORY_NAMES) else f"category_{code}"


def _what(scenario, scenario_path, sc_hash: str, seed: int, seeds: list[int], fn_name: str) -> dict:
    """What a manifest says is being made: the scenario, the seeds and the episode function."""
    family = {"family": [v.field for v in scenario.family]} if getattr(scenario, "family", None) else {}
    return {"scenario": scenario.name, "scenario_hash": sc_hash, "scenario_path": str(scenario_path),
            "backend": scenario.backend, **family, "base_seed": seed, "episode_seed_rule": EPISODE_SEED_RULE,
            "episodes_requested": len(seeds), "episode_seeds": seeds, "episode_fn": fn_name}


def build_manifest(scenario, scenario_path, sc_hash, seed, seeds, done, failed, fn_name, executor,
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
        **_what(scenario, scenario_path, sc_hash, seed, seeds, fn_name),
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


def in_progress_manifest(scenario, scenario_path, sc_hash, seed, seeds, fn_name, executor,
                          workers) -> dict:
    """The manifest a run writes before its first episode: what is being made, no episodes."""
    return {
        "schema_version": MANIFEST_SCHEMA_VERSION,
        "in_progress": True,
        "complete": False,
        **_what(scenario, scenario_path, sc_hash, seed, seeds, fn_name),
        "episodes": [],
        "failed": [],
        "content_hash": "",
        "executor": executor,
        "workers": workers,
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


def read_manifest_raw(p: Path) -> dict:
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
    data = read_manifest_raw(p)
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
