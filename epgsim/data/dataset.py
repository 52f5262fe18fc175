"""Windows for training and evaluation: from a generated dataset or from NGSIM CSV.

`open_windows` reads either source into a list of `Window`; `WindowDataset` and
`collate_windows` turn them into padded torch batches; `split_by_episode` splits by scene so
that windows of one episode (or one NGSIM file) never land on both sides.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from epgsim.data.windows import WINDOW_KINDS, Window, stack_windows
from epgsim.errors import UserError


def _is_dataset_dir(p: Path) -> bool:
    from epgsim.data.generate import MANIFEST_NAME

    return p.is_dir() and (p / MANIFEST_NAME).is_file()


def open_windows(path: str | os.PathLike, *, stride: int = 1, n_lanes: int | None = None,
                 verify: bool = True) -> list[Window]:
    """Every window under ``path``, which is one of:

    - a generated dataset directory (``manifest.json`` + ``shards/``, see
      `epgsim.data.generate`): the windows of its episodes in episode order; with ``verify``
      each shard's content hash is checked against the manifest;
    - a single shard file (``.npz``);
    - an NGSIM CSV file or a directory of them (``*.csv``): each file is read with
      `read_ngsim_csv` and cut with `cut_windows` (every vehicle as ego, current frames every
      ``stride`` frames, kind "natural", ``scene_id`` = file name without ``.csv``,
      ``source`` "ngsim"); ``n_lanes`` goes to the reader.

    Anything else is a UserError naming the path.
    """
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such file or directory (expected a generated dataset directory, "
                        f"a shard file or NGSIM CSV)")
    if _is_dataset_dir(p):
        return _open_dataset(p, verify)
    if p.is_file() and p.suffix == ".npz":
        from epgsim.data.shards import read_shard

        return read_shard(p)
    if p.is_file() and p.suffix.lower() == ".csv":
        return _open_ngsim([p], stride, n_lanes)
    if p.is_dir():
        csvs = sorted(q for q in p.glob("*.csv") if q.is_file())
        if csvs:
            return _open_ngsim(csvs, stride, n_lanes)
        raise UserError(f"{p}: neither a generated dataset (no manifest.json) nor a directory of "
                        f"NGSIM CSV files (no *.csv)")
    raise UserError(f"{p}: not a dataset directory, a shard (.npz) or an NGSIM CSV file (.csv)")


def _open_dataset(p: Path, verify: bool) -> list[Window]:
    from epgsim.data.generate import load_manifest
    from epgsim.data.shards import ShardError, read_shard_arrays, windows_from_arrays

    manifest = load_manifest(p)
    out: list[Window] = []
    for e in manifest["episodes"]:
        shard = p / e["shard"]
        header, arrays = read_shard_arrays(shard)
        if verify and header["content_sha256"] != e["shard_hash"]:
            raise ShardError(f"{shard}: content hash differs from the one in {p / 'manifest.json'} "
                             f"(the shard was replaced after the manifest was written)")
        out.extend(windows_from_arrays(header, arrays))
    return out


def _open_ngsim(files: list[Path], stride: int, n_lanes: int | None) -> list[Window]:
    from epgsim.data.ngsim import NgsimFormatError, read_ngsim_csv
    from epgsim.data.windows import cut_windows

    out: list[Window] = []
    for f in files:
        try:
            (tracks,) = read_ngsim_csv(f, n_lanes=n_lanes)
        except NgsimFormatError as e:
            raise UserError(str(e)) from None
        out.extend(cut_windows(tracks, stride=stride, kind="natural", scene_id=f.stem,
                               source="ngsim"))
    return out


# --------------------------------------------------------------------------------------------
# torch


def _torch():
    import torch

    return torch


try:  # the base class needs torch at import time; torch is a core dependency
    from torch.utils.data import Dataset as _TorchDataset
except ImportError:  # pragma: no cover
    _TorchDataset = object  # type: ignore[assignment,misc]


class WindowDataset(_TorchDataset):
    """A map-style torch dataset of `Window` (items are Window objects; batch them with
    `collate_windows`). ``source``: a path for `open_windows` or a sequence of windows."""

    def __init__(self, source: str | os.PathLike | Sequence[Window], **open_kwargs):
        if isinstance(source, (str, os.PathLike)):
            self.windows: Sequence[Window] = open_windows(source, **open_kwargs)
        else:
            self.windows = list(source)

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, i: int) -> Window:
        return self.windows[i]


def collate_windows(batch: Sequence[Window], n_max: int | None = None) -> dict:
    """Pad a batch to its largest scene (or ``n_max`` agents) with `stack_windows`; torch tensors:

        history (B, N, 16, 2) float32, history_valid (B, N, 16) bool,
        future (B, N, 25, 2) float32, future_valid (B, N, 25) bool,
        category (B, N) long (padding 0), agent_mask (B, N) bool (True = a real agent),
        ego_plan (B, 25, 2) float32, size (B, N, 2) float32,
        ids (B, N) long (padding -1), lane (B, N) long (padding -1),
        kind (B,) long (index into WINDOW_KINDS: 0 natural, 1 planned)
    """
    torch = _torch()
    s = stack_windows(list(batch), n_max=n_max)
    f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, np.float32))  # noqa: E731
    b = lambda a: torch.from_numpy(np.ascontiguousarray(a, bool))  # noqa: E731
    i64 = lambda a: torch.from_numpy(np.ascontiguousarray(a, np.int64))  # noqa: E731
    return {
        "history": f32(s["history"]),
        "history_valid": b(s["history_valid"]),
        "future": f32(s["future"]),
        "future_valid": b(s["future_valid"]),
        "category": i64(s["category"]),
        "agent_mask": b(s["agent_mask"]),
        "ego_plan": f32(s["ego_plan"]),
        "size": f32(s["size"]),
        "ids": i64(s["ids"]),
        "lane": i64(s["lane"]),
        "kind": torch.tensor([WINDOW_KINDS.index(w.kind) for w in batch], dtype=torch.long),
    }


def make_loader(source: str | os.PathLike | Sequence[Window] | WindowDataset, batch_size: int,
                shuffle: bool = True, seed: int = 0, num_workers: int = 0, drop_last: bool = False):
    """A DataLoader of padded batches (`collate_windows`) over ``source`` (a path for
    `open_windows`, a sequence of windows or a WindowDataset). The shuffle order comes from a
    torch Generator seeded with ``seed``: the same seed gives the same batches."""
    torch = _torch()
    from torch.utils.data import DataLoader

    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    ds = source if isinstance(source, WindowDataset) else WindowDataset(source)
    g = torch.Generator()
    g.manual_seed(int(seed))
    return DataLoader(ds, batch_size=batch_size, shuffle=shuffle, generator=g,
                      collate_fn=collate_windows, num_workers=num_workers, drop_last=drop_last)


def split_by_episode(windows: Sequence[Window], val_fraction: float, seed: int = 0
                     ) -> tuple[list[Window], list[Window]]:
    """Split windows into (train, val) by ``scene_id`` (one episode or one NGSIM file): the
    distinct scene ids, sorted, are permuted by ``numpy.random.default_rng(seed)`` and the first
    ``round(val_fraction * n_scenes)`` go to val (at least one when ``0 < val_fraction`` and
    there are 2+ scenes, at most ``n_scenes - 1`` when ``val_fraction < 1``). Windows keep their
    order within each side. Deterministic in (scene ids, val_fraction, seed)."""
    if not 0.0 <= val_fraction <= 1.0:
        raise ValueError(f"val_fraction must be in [0, 1], got {val_fraction}")
    scenes = sorted({w.scene_id for w in windows})
    n = len(scenes)
    n_val = int(round(val_fraction * n))
    if n >= 2:
        if val_fraction > 0:
            n_val = max(n_val, 1)
        if val_fraction < 1:
            n_val = min(n_val, n - 1)
    order = np.random.default_rng(seed).permutation(n)
    val_scenes = {scenes[k] for k in order[:n_val]}
    train = [w for w in windows if w.scene_id not in val_scenes]
    val = [w for w in windows if w.scene_id in val_scenes]
    return train, val


def decision_groups(windows: Sequence[Window]) -> list[list[int]]:
    """Indices of the windows that share one decision: the same scene, ego and current time,
    the same agents in the same order and the same history -- the main line's window and the
    counterfactual branches played from it (`epgsim.data.episodes`), which differ only in the
    ego's future and the futures it caused. Each group has 2+ members, the first in window
    order first (the reference a plan effect is measured against); a window whose agents or
    history differ from its group's first is left out of the group. Groups in the order of
    their first member."""
    by_key: dict[tuple, list[int]] = {}
    for i, w in enumerate(windows):
        by_key.setdefault((w.scene_id, w.ego_id, round(float(w.t_s), 6)), []).append(i)
    groups = []
    for members in by_key.values():
        if len(members) < 2:
            continue
        r = windows[members[0]]
        same = [members[0]] + [i for i in members[1:]
                               if np.array_equal(windows[i].ids, r.ids)
                               and np.array_equal(windows[i].history_valid, r.history_valid)
                               and np.array_equal(windows[i].history, r.history)]
        if len(same) >= 2:
            groups.append(same)
    return groups


def group_members(windows: Sequence[Window], groups: Sequence[Sequence[int]]) -> tuple[list[Window], list[int]]:
    """The members of ``groups``, one group after the other, and each one's group reference:
    its index in that list (the reference points at itself)."""
    members, ref = [], []
    for g in groups:
        ref += [len(members)] * len(g)
        members += [windows[i] for i in g]
    return members, ref


def collate_groups(windows: Sequence[Window], groups: Sequence[Sequence[int]]) -> dict:
    """`collate_windows` of `group_members` plus ``ref`` (B,) long."""
    torch = _torch()
    members, ref = group_members(windows, groups)
    b = collate_windows(members)
    b["ref"] = torch.tensor(ref, dtype=torch.long)
    return b
