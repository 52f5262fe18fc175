"""Window shards: one compressed file of `Window` samples (usually one episode).

Format (version `SHARD_VERSION`): a ZIP archive readable by ``numpy.load`` (an ``.npz``), written
entry by entry so that the same windows and meta always give the same bytes: entries sorted by
name, DEFLATE level 6, a fixed date (1980-01-01), fixed permissions, no extra fields.

Entries:
    header.json -- {"format": "epgsim-shard", "version": 1, "n_windows", "n_agents",
                    "strings": {"scene_id": [...], "source": [...]}, "meta": {...},
                    "content_sha256": "..."}
    one ``.npy`` per array (numpy format, no pickles), RAGGED: the agents of all windows are
    concatenated (A agents in all), window ``i`` owns agents ``offsets[i]:offsets[i+1]``, so
    nothing is padded on disk.

    per window (W):  offsets (W+1,) int64; kind (W,) uint8 (index into `WINDOW_KINDS`);
                     ego_plan (W, 25, 2) float64; origin (W, 2) float64; heading_rad (W,) float64;
                     t_s (W,) float64; frame (W,) int64;
                     scene_index, source_index (W,) int32 (into the header's string tables)
    per agent (A):   history (A, 16, 2) float64; history_valid (A, 16) bool;
                     future (A, 25, 2) float64; future_valid (A, 25) bool; category (A,) int8;
                     ids (A,) int64; size (A, 2) float64; lane (A,) int16

Arrays are stored in the Window's own dtypes (float64 positions), so a round trip is exact.

`shard_content_hash` is the sha256 of the canonical content (array names, dtypes, shapes and
bytes in name order, then the string tables), NOT of the file bytes: it does not depend on the
compression or the ZIP layout, and it excludes ``meta``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import struct
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epgsim.atomic import write_bytes
from epgsim.data.windows import N_FUTURE, N_HISTORY, WINDOW_KINDS, Window
from epgsim.errors import UserError

SHARD_FORMAT = "epgsim-shard"
SHARD_VERSION = 1
SHARD_SUFFIX = ".npz"

_HEADER = "header.json"
_DATE = (1980, 1, 1, 0, 0, 0)
_LEVEL = 6

#: name -> (dtype, trailing shape); "W" arrays have one row per window, "A" one per agent
_WINDOW_ARRAYS = {
    "kind": (np.dtype("u1"), ()),
    "ego_plan": (np.dtype("<f8"), (N_FUTURE, 2)),
    "origin": (np.dtype("<f8"), (2,)),
    "heading_rad": (np.dtype("<f8"), ()),
    "t_s": (np.dtype("<f8"), ()),
    "frame": (np.dtype("<i8"), ()),
    "scene_index": (np.dtype("<i4"), ()),
    "source_index": (np.dtype("<i4"), ()),
}
_AGENT_ARRAYS = {
    "history": (np.dtype("<f8"), (N_HISTORY, 2)),
    "history_valid": (np.dtype("?"), (N_HISTORY,)),
    "future": (np.dtype("<f8"), (N_FUTURE, 2)),
    "future_valid": (np.dtype("?"), (N_FUTURE,)),
    "category": (np.dtype("i1"), ()),
    "ids": (np.dtype("<i8"), ()),
    "size": (np.dtype("<f8"), (2,)),
    "lane": (np.dtype("<i2"), ()),
}
_ARRAY_NAMES = sorted(["offsets", *_WINDOW_ARRAYS, *_AGENT_ARRAYS])


class ShardError(UserError):
    """A shard file that cannot be read: missing, truncated, corrupt, wrong format or version."""


@dataclass(frozen=True)
class ShardInfo:
    """What `shard_info` reads from a shard without building Windows."""

    path: Path
    meta: dict
    content_hash: str
    n_windows: int
    n_agents: int
    #: agents per category code over all windows, windows per ego category code, windows per kind
    agents_by_category: dict[int, int]
    windows_by_ego_category: dict[int, int]
    windows_by_kind: dict[str, int]


# --------------------------------------------------------------------------------------------
# encoding


def _to_arrays(windows: list[Window]) -> tuple[dict[str, np.ndarray], dict[str, list[str]]]:
    W = len(windows)
    n = np.fromiter((w.n_agents for w in windows), np.int64, W)
    offsets = np.zeros(W + 1, np.int64)
    np.cumsum(n, out=offsets[1:])
    arrays: dict[str, np.ndarray] = {"offsets": offsets}

    def cat(attr: str, dtype: np.dtype, tail: tuple) -> np.ndarray:
        if W == 0:
            return np.zeros((0, *tail), dtype)
        return np.concatenate([np.asarray(getattr(w, attr)).astype(dtype, copy=False).reshape(-1, *tail)
                               for w in windows])

    for name, (dtype, tail) in _AGENT_ARRAYS.items():
        arrays[name] = cat(name, dtype, tail)
        if arrays[name].shape[0] != offsets[-1]:
            raise ValueError(f"windows: {name} has {arrays[name].shape[0]} rows for {offsets[-1]} agents")

    strings: dict[str, list[str]] = {"scene_id": [], "source": []}

    def index(table: list[str], values: list[str]) -> np.ndarray:
        pos: dict[str, int] = {}
        out = np.zeros(len(values), np.int32)
        for i, v in enumerate(values):
            v = str(v)
            if v not in pos:
                pos[v] = len(table)
                table.append(v)
            out[i] = pos[v]
        return out

    arrays["kind"] = np.array([WINDOW_KINDS.index(w.kind) for w in windows], np.uint8)
    arrays["ego_plan"] = (np.stack([np.asarray(w.ego_plan, np.float64) for w in windows])
                          if W else np.zeros((0, N_FUTURE, 2)))
    arrays["origin"] = (np.stack([np.asarray(w.origin, np.float64).reshape(2) for w in windows])
                        if W else np.zeros((0, 2)))
    arrays["heading_rad"] = np.array([float(w.heading_rad) for w in windows], np.float64)
    arrays["t_s"] = np.array([float(w.t_s) for w in windows], np.float64)
    arrays["frame"] = np.array([int(w.frame) for w in windows], np.int64)
    arrays["scene_index"] = index(strings["scene_id"], [w.scene_id for w in windows])
    arrays["source_index"] = index(strings["source"], [w.source for w in windows])
    return {k: _canonical(arrays[k], k) for k in _ARRAY_NAMES}, strings


def _canonical(a: np.ndarray, name: str) -> np.ndarray:
    dtype = np.dtype("<i8") if name == "offsets" else {**_WINDOW_ARRAYS, **_AGENT_ARRAYS}[name][0]
    return np.ascontiguousarray(a, dtype=dtype)


def _content_hash(arrays: dict[str, np.ndarray], strings: dict[str, list[str]]) -> str:
    h = hashlib.sha256()
    for name in _ARRAY_NAMES:
        a = arrays[name]
        h.update(f"{name}|{a.dtype.str}|{','.join(map(str, a.shape))}\n".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(json.dumps(strings, sort_keys=True, ensure_ascii=True).encode())
    return h.hexdigest()


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, version=(1, 0), allow_pickle=False)
    return buf.getvalue()


def encode_shard(windows: list[Window], meta: dict | None = None) -> tuple[bytes, str]:
    """The shard file's bytes for ``windows`` and ``meta`` (JSON-serialisable), and its content
    hash. Deterministic: the same windows and meta give the same bytes."""
    data, digest, _ = encode_shard_counted(windows, meta)
    return data, digest


def encode_shard_counted(windows: list[Window], meta: dict | None = None) -> tuple[bytes, str, dict]:
    """`encode_shard` plus the shard's `counts_from_arrays`."""
    windows = list(windows)
    arrays, strings = _to_arrays(windows)
    digest = _content_hash(arrays, strings)
    header = {
        "format": SHARD_FORMAT,
        "version": SHARD_VERSION,
        "n_windows": len(windows),
        "n_agents": int(arrays["offsets"][-1]),
        "strings": strings,
        "meta": meta or {},
        "content_sha256": digest,
    }
    try:
        header_bytes = (json.dumps(header, sort_keys=True, indent=1, ensure_ascii=True,
                                   allow_nan=False) + "\n").encode()
    except (TypeError, ValueError) as e:
        raise ValueError(f"shard meta must be plain JSON: {e}") from None
    entries = {_HEADER: header_bytes}
    entries.update({f"{name}.npy": _npy_bytes(a) for name, a in arrays.items()})
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", allowZip64=True) as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # unix, whatever the platform
            info.external_attr = 0o644 << 16
            zf.writestr(info, entries[name], compress_type=zipfile.ZIP_DEFLATED, compresslevel=_LEVEL)
    return buf.getvalue(), digest, counts_from_arrays(arrays)


def write_shard(path: str | os.PathLike, windows: list[Window], meta: dict | None = None) -> str:
    """Write ``windows`` (and ``meta``, plain JSON) to the shard ``path`` atomically and
    byte-reproducibly; returns the shard's content hash (`shard_content_hash`)."""
    data, digest = encode_shard(windows, meta)
    write_bytes(path, data)
    return digest


# --------------------------------------------------------------------------------------------
# decoding


def _read(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """Header and verified arrays of a shard; every failure is a ShardError naming the file."""
    def bad(why: str) -> ShardError:
        return ShardError(f"{path}: not a valid epgsim shard: {why}")

    if not path.exists():
        raise ShardError(f"{path}: no such shard file")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            if _HEADER not in names:
                raise bad(f"no {_HEADER} entry")
            header = json.loads(zf.read(_HEADER).decode())
            if not isinstance(header, dict) or header.get("format") != SHARD_FORMAT:
                raise bad(f"{_HEADER} does not describe an {SHARD_FORMAT!r} file")
            version = header.get("version")
            if version != SHARD_VERSION:
                raise ShardError(f"{path}: shard format version {version!r}; this epgsim reads "
                                 f"version {SHARD_VERSION} (regenerate the dataset)")
            for key in ("n_windows", "n_agents", "strings", "meta", "content_sha256"):
                if key not in header:
                    raise bad(f"{_HEADER} has no {key!r}")
            arrays = {}
            for name in _ARRAY_NAMES:
                entry = f"{name}.npy"
                if entry not in names:
                    raise bad(f"missing array {entry}")
                with zf.open(entry) as fh:
                    arrays[name] = np.lib.format.read_array(io.BytesIO(fh.read()), allow_pickle=False)
    except ShardError:
        raise
    except zipfile.BadZipFile as e:
        raise bad(f"truncated or corrupt ZIP ({e})") from None
    except (zlib.error, EOFError, struct.error, NotImplementedError, RuntimeError) as e:
        raise bad(f"truncated or corrupt data ({e})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise bad(f"unreadable {_HEADER} ({e})") from None
    except (ValueError, TypeError, KeyError, IndexError) as e:
        raise bad(f"bad array data ({e})") from None
    except OSError as e:
        raise ShardError(f"{path}: cannot read shard: {e.strerror or e}") from None
    _check(path, header, arrays)
    return header, arrays


def _check(path: Path, header: dict, arrays: dict[str, np.ndarray]) -> None:
    def bad(why: str) -> ShardError:
        return ShardError(f"{path}: not a valid epgsim shard: {why}")

    try:
        W, A = int(header["n_windows"]), int(header["n_agents"])
        strings = header["strings"]
        tables = {k: list(strings[k]) for k in ("scene_id", "source")}
    except (TypeError, ValueError, KeyError) as e:
        raise bad(f"bad {_HEADER} ({e})") from None
    off = arrays["offsets"]
    if off.dtype != np.dtype("<i8") or off.shape != (W + 1,):
        raise bad(f"offsets has shape {off.shape} {off.dtype}, expected ({W + 1},) int64")
    if off[0] != 0 or off[-1] != A or np.any(np.diff(off) < 1):
        raise bad("offsets are not increasing from 0 to the agent count")
    for group, rows in ((_WINDOW_ARRAYS, W), (_AGENT_ARRAYS, A)):
        for name, (dtype, tail) in group.items():
            a = arrays[name]
            if a.dtype != dtype or a.shape != (rows, *tail):
                raise bad(f"{name} has shape {a.shape} {a.dtype}, expected {(rows, *tail)} {dtype}")
    if W and (arrays["kind"].max() >= len(WINDOW_KINDS)):
        raise bad("kind codes out of range")
    for name, table in (("scene_index", "scene_id"), ("source_index", "source")):
        ix = arrays[name]
        if W and (ix.min() < 0 or ix.max() >= len(tables[table])):
            raise bad(f"{name} out of range of the {table} table")
    digest = _content_hash(arrays, tables)
    if digest != header["content_sha256"]:
        raise bad("content hash mismatch (the data was altered after it was written)")


def read_shard_arrays(path: str | os.PathLike) -> tuple[dict, dict[str, np.ndarray]]:
    """The verified ``(header, arrays)`` of a shard (ragged layout, module docstring)."""
    return _read(Path(path))


def windows_from_arrays(header: dict, arrays: dict[str, np.ndarray]) -> list[Window]:
    """Windows of a shard read by `read_shard_arrays` (arrays are copies, not views)."""
    off = arrays["offsets"]
    scene_ids = header["strings"]["scene_id"]
    sources = header["strings"]["source"]
    out = []
    for i in range(off.shape[0] - 1):
        a, b = int(off[i]), int(off[i + 1])
        out.append(Window(
            history=arrays["history"][a:b].copy(),
            history_valid=arrays["history_valid"][a:b].copy(),
            future=arrays["future"][a:b].copy(),
            future_valid=arrays["future_valid"][a:b].copy(),
            category=arrays["category"][a:b].copy(),
            ids=arrays["ids"][a:b].copy(),
            size=arrays["size"][a:b].copy(),
            lane=arrays["lane"][a:b].copy(),
            ego_plan=arrays["ego_plan"][i].copy(),
            origin=arrays["origin"][i].copy(),
            heading_rad=float(arrays["heading_rad"][i]),
            t_s=float(arrays["t_s"][i]),
            kind=WINDOW_KINDS[int(arrays["kind"][i])],
            frame=int(arrays["frame"][i]),
            scene_id=scene_ids[int(arrays["scene_index"][i])],
            source=sources[int(arrays["source_index"][i])],
        ))
    return out


def read_shard(path: str | os.PathLike) -> list[Window]:
    """The windows of the shard ``path``, in the order they were written."""
    return windows_from_arrays(*read_shard_arrays(path))


def read_shard_meta(path: str | os.PathLike) -> dict:
    """The ``meta`` stored with a shard (the whole shard is verified)."""
    return read_shard_arrays(path)[0]["meta"]


def shard_content_hash(path: str | os.PathLike) -> str:
    """sha256 of the shard's canonical content (module docstring), recomputed from the arrays
    and checked against the hash stored at write time (a mismatch is a ShardError)."""
    return read_shard_arrays(path)[0]["content_sha256"]


def shard_info(path: str | os.PathLike) -> ShardInfo:
    """Meta, content hash and counts of a shard, without building Windows."""
    path = Path(path)
    header, arrays = _read(path)
    return ShardInfo(path=path, meta=header["meta"], content_hash=header["content_sha256"],
                     n_windows=int(header["n_windows"]), n_agents=int(header["n_agents"]),
                     **counts_from_arrays(arrays))


def counts_from_arrays(arrays: dict[str, np.ndarray]) -> dict:
    """agents_by_category, windows_by_ego_category (category code -> count), windows_by_kind."""
    cat = arrays["category"].astype(np.int64)
    ego = cat[arrays["offsets"][:-1]] if arrays["offsets"].shape[0] > 1 else cat[:0]
    kinds = arrays["kind"].astype(np.int64)

    def tally(a: np.ndarray) -> dict[int, int]:
        values, counts = np.unique(a, return_counts=True)
        return {int(v): int(c) for v, c in zip(values, counts)}

    return {
        "agents_by_category": tally(cat),
        "windows_by_ego_category": tally(ego),
        "windows_by_kind": {WINDOW_KINDS[k]: c for k, c in tally(kinds).items()},
    }


def counts_from_windows(windows: list[Window]) -> dict:
    """Same as `counts_from_arrays`, from Window objects."""
    return counts_from_arrays(_to_arrays(list(windows))[0])
