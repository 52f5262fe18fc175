import shutil
from pathlib import Path

import pytest
import torch
from test_shards import assert_same_windows, make_windows

from epgsim.data.dataset import (
    WindowDataset,
    collate_windows,
    make_loader,
    open_windows,
    split_by_episode,
)
from epgsim.data.generate import episode_seed, generate
from epgsim.data.shards import ShardError, write_shard
from epgsim.errors import UserError
from epgsim.scenario import parse_scenario

NGSIM_DIR = Path("/work/shared/data/ngsim_us101_dev")
NGSIM_FILE = NGSIM_DIR / "USA_US101-10_1_T-1.csv"
needs_ngsim = pytest.mark.skipif(not NGSIM_FILE.exists(), reason="NGSIM dev data not available")


def _episode(scenario, seed):
    return make_windows(seed, n=3, scene_id=f"ep-{seed}")


def _windows_with_sizes(sizes, scenes=None):
    out = []
    for k, n in enumerate(sizes):
        w = None
        s = 0
        while w is None or w.n_agents != n:  # fake windows with the wanted agent count
            w = make_windows(1000 * k + s, n=1, scene_id=scenes[k] if scenes else f"s{k}")[0]
            s += 1
        out.append(w)
    return out


def test_loader_pads_each_batch_to_its_largest_scene():
    sizes = [1, 3, 5, 2, 4, 4, 1]
    ws = _windows_with_sizes(sizes)
    loader = make_loader(ws, batch_size=2, shuffle=False, seed=0)
    batches = list(loader)
    assert len(batches) == 4
    for b, chunk in zip(batches, [sizes[i:i + 2] for i in range(0, len(sizes), 2)]):
        B, N = b["agent_mask"].shape
        assert (B, N) == (len(chunk), max(chunk))
        assert b["agent_mask"].sum(1).tolist() == chunk
        assert b["history"].shape == (B, N, 16, 2) and b["history"].dtype == torch.float32
        assert b["future"].shape == (B, N, 25, 2) and b["future_valid"].dtype == torch.bool
        assert b["history_valid"].dtype == torch.bool and b["category"].dtype == torch.long
        assert b["ego_plan"].shape == (B, 25, 2) and b["ego_plan"].dtype == torch.float32
        assert not b["history_valid"][~b["agent_mask"]].any()  # padding is masked
        assert (b["history"][~b["agent_mask"]] == 0).all()
    first = batches[0]
    assert torch.allclose(first["history"][1, :3], torch.from_numpy(ws[1].history).float())
    assert first["kind"].tolist() == [("natural", "planned").index(w.kind) for w in ws[:2]]


def test_loader_shuffle_is_seeded():
    ws = _windows_with_sizes([1, 2, 3, 4, 5, 1, 2, 3])

    def order(seed):
        return [tuple(b["ids"][:, 0].tolist()) for b in make_loader(ws, 3, shuffle=True, seed=seed)]

    assert order(4) == order(4)
    assert any(order(4) != order(s) for s in (5, 6, 7))


def test_dataset_and_collate_direct():
    ws = make_windows(3, n=4)
    ds = WindowDataset(ws)
    assert len(ds) == 4 and ds[2] is ws[2]
    b = collate_windows([ds[0], ds[1]], n_max=8)
    assert b["agent_mask"].shape == (2, 8)


def test_open_generated_dataset(tmp_path):
    sc = parse_scenario({"name": "ds", "backend": "sumo"})
    m = generate(sc, "ds.yaml", tmp_path / "d", 3, 5, episode_fn=_episode, progress=False)
    ws = open_windows(tmp_path / "d")
    expected = [w for i in range(3) for w in _episode(sc, episode_seed(5, i))]
    assert_same_windows(ws, expected) and len(ws) == m["total_windows"]
    assert_same_windows(open_windows(tmp_path / "d" / m["episodes"][1]["shard"]), expected[3:6])
    ds = WindowDataset(tmp_path / "d")
    assert len(ds) == 9
    assert sum(b["agent_mask"].shape[0] for b in make_loader(tmp_path / "d", 4, True, 0)) == 9
    # a shard replaced after the manifest was written is caught
    write_shard(tmp_path / "d" / m["episodes"][0]["shard"], make_windows(99), m["episodes"][0])
    with pytest.raises(ShardError, match="manifest"):
        open_windows(tmp_path / "d")


@needs_ngsim
def test_open_ngsim_csv_file_and_dir(tmp_path):
    ws = open_windows(NGSIM_FILE)
    assert len(ws) == 25
    assert {w.kind for w in ws} == {"natural"} and {w.scene_id for w in ws} == {NGSIM_FILE.stem}
    assert all(w.source == "ngsim" and w.history_valid[0].all() for w in ws)
    d = tmp_path / "ngsim"
    d.mkdir()
    for f in (NGSIM_FILE, NGSIM_DIR / "USA_US101-3_5_T-1.csv", NGSIM_DIR / "USA_US101-4_1_T-1.csv"):
        shutil.copy(f, d)
    both = open_windows(d)
    assert len(both) > 25 and len({w.scene_id for w in both}) >= 2
    batch = next(iter(make_loader(d, batch_size=8, shuffle=False, seed=0)))
    assert batch["history"].shape[0] == 8


def test_open_windows_errors(tmp_path):
    with pytest.raises(UserError, match="missing-thing"):
        open_windows(tmp_path / "missing-thing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(UserError, match="empty"):
        open_windows(empty)
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    with pytest.raises(UserError, match="notes.txt"):
        open_windows(txt)
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(UserError, match="bad.csv"):
        open_windows(bad)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "manifest.json").write_text("{")
    with pytest.raises(UserError, match="manifest"):
        open_windows(broken)


def test_split_by_episode():
    scenes = [f"ep-{k % 10}" for k in range(40)]
    ws = _windows_with_sizes([1 + k % 3 for k in range(40)], scenes)
    train, val = split_by_episode(ws, 0.2, seed=1)
    assert len(train) + len(val) == 40
    tr, va = {w.scene_id for w in train}, {w.scene_id for w in val}
    assert len(va) == 2 and len(tr) == 8 and not tr & va
    again = split_by_episode(ws, 0.2, seed=1)
    assert [id(w) for w in again[1]] == [id(w) for w in val]  # deterministic
    assert [w.scene_id for w in val] == [s for s in scenes if s in va]  # order kept
    assert any({w.scene_id for w in split_by_episode(ws, 0.2, seed=s)[1]} != va for s in range(2, 6))
    assert split_by_episode(ws, 0.0, 0)[1] == []
    assert len({w.scene_id for w in split_by_episode(ws, 0.01, 0)[1]}) == 1
    with pytest.raises(ValueError):
        split_by_episode(ws, 1.5, 0)
