import io
import json
import os
import zipfile

import numpy as np
import pytest

from epgsim.data import shards
from epgsim.data.shards import (
    SHARD_VERSION,
    ShardError,
    encode_shard,
    read_shard,
    read_shard_meta,
    shard_content_hash,
    shard_info,
    write_shard,
)
from epgsim.data.windows import N_FUTURE, N_HISTORY, WINDOW_KINDS, Window
from epgsim.errors import UserError

FIELDS = ("history", "history_valid", "future", "future_valid", "category", "ids", "size", "lane",
          "ego_plan", "origin")
SCALARS = ("heading_rad", "t_s", "kind", "frame", "scene_id", "source")


def make_windows(seed: int, n: int | None = None, scene_id: str | None = None) -> list[Window]:
    """A few small windows, a deterministic function of ``seed`` (the fake episode's output)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 4)) if n is None else n
    out = []
    for k in range(n):
        N = int(rng.integers(1, 6))
        hv = rng.random((N, N_HISTORY)) > 0.2
        fv = rng.random((N, N_FUTURE)) > 0.2
        hv[0], fv[0] = True, True
        hist = np.where(hv[..., None], rng.normal(size=(N, N_HISTORY, 2)), 0.0)
        fut = np.where(fv[..., None], rng.normal(size=(N, N_FUTURE, 2)), 0.0)
        out.append(Window(
            history=hist, history_valid=hv, future=fut, future_valid=fv,
            category=rng.integers(0, 3, N).astype(np.int8),
            ids=rng.permutation(100)[:N].astype(np.int64), size=rng.uniform(1, 10, (N, 2)),
            lane=rng.integers(0, 5, N).astype(np.int16), ego_plan=fut[0].copy(),
            origin=rng.normal(size=2) * 100, heading_rad=float(rng.normal()), t_s=float(k),
            kind=WINDOW_KINDS[int(rng.integers(2))], frame=15 + k,
            scene_id=scene_id if scene_id is not None else f"fake-{seed}", source="fake",
        ))
    return out


def assert_same_windows(a: list[Window], b: list[Window]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for f in FIELDS:
            u, v = getattr(x, f), getattr(y, f)
            assert u.dtype == v.dtype and u.shape == v.shape, f
            assert np.array_equal(u, v), f
        for f in SCALARS:
            assert getattr(x, f) == getattr(y, f), f


def test_round_trip_identical(tmp_path):
    ws = make_windows(1, n=5) + make_windows(2, n=3, scene_id="other")
    p = tmp_path / "s.npz"
    digest = write_shard(p, ws, {"episode": 3, "note": "x"})
    back = read_shard(p)
    assert_same_windows(ws, back)
    assert read_shard_meta(p) == {"episode": 3, "note": "x"}
    assert shard_content_hash(p) == digest
    info = shard_info(p)
    assert info.n_windows == 8 and info.n_agents == sum(w.n_agents for w in ws)
    cats = np.concatenate([w.category for w in ws])
    assert info.agents_by_category == {int(c): int((cats == c).sum()) for c in np.unique(cats)}
    # it is an npz: numpy reads it too
    with np.load(p) as z:
        assert z["history"].shape == (info.n_agents, N_HISTORY, 2)


def test_empty_shard_round_trip(tmp_path):
    p = tmp_path / "e.npz"
    write_shard(p, [], {})
    assert read_shard(p) == []


def test_same_windows_same_bytes(tmp_path):
    ws = make_windows(7, n=4)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    write_shard(a, ws, {"k": 1, "j": [1, 2]})
    os.utime(a, (0, 0))  # file times play no part
    write_shard(b, make_windows(7, n=4), {"j": [1, 2], "k": 1})
    assert a.read_bytes() == b.read_bytes()
    # content hash: the arrays only, not meta; any change to the data changes it
    c = tmp_path / "c.npz"
    write_shard(c, ws, {"other": True})
    assert shard_content_hash(c) == shard_content_hash(a) and c.read_bytes() != a.read_bytes()
    ws2 = make_windows(7, n=4)
    ws2[2].history[0, 3, 1] += 1e-9
    assert encode_shard(ws2, {})[1] != shard_content_hash(a)


def test_atomic_write_uses_replace_after_fsync(tmp_path, monkeypatch):
    calls = []
    real_replace, real_fsync = os.replace, os.fsync
    monkeypatch.setattr(shards.os, "fsync", lambda fd: (calls.append("fsync"), real_fsync(fd))[1])

    def replace(src, dst):
        calls.append(("replace", str(src), str(dst)))
        return real_replace(src, dst)

    monkeypatch.setattr(shards.os, "replace", replace)
    p = tmp_path / "d" / "s.npz"
    write_shard(p, make_windows(3), {})
    rep = [c for c in calls if c != "fsync"]
    assert len(rep) == 1
    _, src, dst = rep[0]
    assert dst == str(p) and os.path.dirname(src) == str(p.parent)
    assert os.path.basename(src).startswith(".s.npz.") and src.endswith(".tmp")
    assert calls.index("fsync") < calls.index(rep[0])  # the data is on disk before the rename
    assert sorted(os.listdir(p.parent)) == ["s.npz"]


def test_interrupted_write_leaves_no_shard(tmp_path, monkeypatch):
    def crash(src, dst):
        assert os.path.getsize(src) > 0  # the data went to a temporary file
        raise OSError("simulated crash before the rename")

    monkeypatch.setattr(shards.os, "replace", crash)
    p = tmp_path / "s.npz"
    with pytest.raises(OSError, match="simulated"):
        write_shard(p, make_windows(3), {})
    assert os.listdir(tmp_path) == []  # no shard, and the temporary file is gone
    # an existing shard stays intact when its rewrite is interrupted
    monkeypatch.undo()
    write_shard(p, make_windows(4), {})
    old = p.read_bytes()
    monkeypatch.setattr(shards.os, "replace", crash)
    with pytest.raises(OSError):
        write_shard(p, make_windows(5), {})
    assert p.read_bytes() == old and os.listdir(tmp_path) == ["s.npz"]


def test_truncated_shard_is_a_shard_error(tmp_path):
    p = tmp_path / "s.npz"
    write_shard(p, make_windows(1, n=3), {})
    data = p.read_bytes()
    for cut in (len(data) // 2, len(data) - 10, 30):
        p.write_bytes(data[:cut])
        with pytest.raises(ShardError) as e:
            read_shard(p)
        assert str(p) in str(e.value) and "Traceback" not in str(e.value)
        assert isinstance(e.value, UserError)


def test_random_bytes_and_missing_file(tmp_path):
    p = tmp_path / "junk.npz"
    p.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(ShardError, match="junk.npz"):
        read_shard(p)
    with pytest.raises(ShardError, match="nope.npz"):
        read_shard(tmp_path / "nope.npz")


def _rewrite(src, dst, edit_header=None, drop=None, flip=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if name == drop:
                continue
            data = zin.read(name)
            if name == "header.json" and edit_header:
                h = json.loads(data)
                edit_header(h)
                data = json.dumps(h).encode()
            if name == flip:
                b = bytearray(data)
                b[-1] ^= 0xFF
                data = bytes(b)
            zout.writestr(name, data)


def test_wrong_version_missing_key_bad_data(tmp_path):
    p = tmp_path / "s.npz"
    write_shard(p, make_windows(1, n=3), {})
    q = tmp_path / "q.npz"
    _rewrite(p, q, edit_header=lambda h: h.update(version=SHARD_VERSION + 1))
    with pytest.raises(ShardError, match=r"q\.npz.*version"):
        read_shard(q)
    _rewrite(p, q, drop="future.npy")
    with pytest.raises(ShardError, match=r"q\.npz.*future\.npy"):
        read_shard(q)
    _rewrite(p, q, edit_header=lambda h: h.pop("content_sha256"))
    with pytest.raises(ShardError, match=r"q\.npz.*content_sha256"):
        read_shard(q)
    _rewrite(p, q, edit_header=lambda h: h.update(format="other"))
    with pytest.raises(ShardError, match=r"q\.npz"):
        read_shard(q)
    _rewrite(p, q, flip="history.npy")  # valid zip, altered data
    with pytest.raises(ShardError, match=r"q\.npz.*hash"):
        shard_content_hash(q)
    with zipfile.ZipFile(q, "w") as z:
        z.writestr("header.json", b"{not json")
    with pytest.raises(ShardError, match=r"q\.npz.*header"):
        read_shard(q)


def test_meta_must_be_json(tmp_path):
    with pytest.raises(ValueError, match="JSON"):
        write_shard(tmp_path / "s.npz", make_windows(1), {"x": object()})
    assert not (tmp_path / "s.npz").exists()


def test_zip_entries_are_fixed(tmp_path):
    p = tmp_path / "s.npz"
    write_shard(p, make_windows(2), {})
    with zipfile.ZipFile(io.BytesIO(p.read_bytes())) as z:
        infos = z.infolist()
    names = [i.filename for i in infos]
    assert names == sorted(names) and "header.json" in names
    assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
    assert {i.compress_type for i in infos} == {zipfile.ZIP_DEFLATED}
