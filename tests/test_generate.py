import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_shards import assert_same_windows, make_windows

from epgsim.data.generate import (
    MANIFEST_NAME,
    content_hash_of,
    episode_seed,
    generate,
    load_manifest,
    shard_name,
)
from epgsim.data.shards import read_shard, write_shard
from epgsim.errors import UserError
from epgsim.scenario import parse_scenario

TESTS_DIR = Path(__file__).resolve().parent
SCENARIO = parse_scenario({"name": "fake", "backend": "sumo", "seed": 3})


def fake_episode(scenario, seed):
    """A stand-in for `run_episode`: deterministic windows from the seed. Environment knobs
    (inherited by worker processes): EPGSIM_FAKE_SLEEP seconds per episode,
    EPGSIM_FAKE_FAIL_SEEDS comma-separated seeds that raise, EPGSIM_FAKE_CRASH_SEEDS seeds that
    kill their process."""
    delay = float(os.environ.get("EPGSIM_FAKE_SLEEP", "0") or 0)
    if delay:
        time.sleep(delay)
    if str(seed) in os.environ.get("EPGSIM_FAKE_CRASH_SEEDS", "").split(","):
        os._exit(3)
    if str(seed) in os.environ.get("EPGSIM_FAKE_FAIL_SEEDS", "").split(","):
        raise RuntimeError(f"simulated simulator error (seed {seed})")
    return make_windows(seed, scene_id=f"{scenario.name}-{seed}")


def _gen(out, episodes=6, seed=11, **kw):
    kw.setdefault("progress", False)
    return generate(SCENARIO, "scenarios/fake.yaml", out, episodes, seed, episode_fn=fake_episode, **kw)


def test_episode_seed_documented_rule():
    import numpy as np

    s = [episode_seed(5, i) for i in range(4)]
    ref = [int(c.generate_state(1, np.uint32)[0]) & 0x7FFFFFFF
           for c in np.random.SeedSequence(5).spawn(4)]
    assert s == ref and len(set(s)) == 4 and all(0 <= x < 2**31 for x in s)
    assert episode_seed(6, 0) != s[0]


def test_manifest_contents(tmp_path):
    m = _gen(tmp_path / "a", episodes=4)
    assert m == load_manifest(tmp_path / "a")
    assert json.loads((tmp_path / "a" / MANIFEST_NAME).read_text()) == m
    seeds = [episode_seed(11, i) for i in range(4)]
    assert m["episode_seeds"] == seeds and m["base_seed"] == 11 and m["episodes_requested"] == 4
    assert m["scenario"] == "fake" and m["scenario_hash"] == SCENARIO.content_hash()
    assert m["scenario_path"] == "scenarios/fake.yaml" and m["complete"] and m["failed"] == []
    windows = [w for s in seeds for w in make_windows(s)]
    assert m["total_windows"] == len(windows) == sum(e["windows"] for e in m["episodes"])
    for i, e in enumerate(m["episodes"]):
        assert e["shard"] == f"shards/{shard_name(i)}" and e["seed"] == seeds[i]
        assert_same_windows(read_shard(tmp_path / "a" / e["shard"]), make_windows(seeds[i]))
    c = m["counts"]
    for k, code in (("car", 0), ("truck", 1), ("motorcycle", 2)):
        assert c["agents_by_category"][k] == sum(int((w.category == code).sum()) for w in windows)
        assert c["windows_by_ego_category"][k] == sum(int(w.category[0] == code) for w in windows)
    for kind in ("natural", "planned"):
        assert c["windows_by_kind"][kind] == sum(w.kind == kind for w in windows)
    assert m["content_hash"] == content_hash_of(m["episodes"])
    assert m["wall_s"] >= 0 and m["windows_per_s"] > 0


@pytest.mark.slow
def test_content_hash_same_for_workers_1_and_2(tmp_path):
    m1 = _gen(tmp_path / "w1", workers=1)
    m2 = _gen(tmp_path / "w2", workers=2)
    assert m1["content_hash"] == m2["content_hash"]
    assert [e["shard_hash"] for e in m1["episodes"]] == [e["shard_hash"] for e in m2["episodes"]]
    for e in m1["episodes"]:  # byte-identical shards whatever process wrote them
        assert (tmp_path / "w1" / e["shard"]).read_bytes() == (tmp_path / "w2" / e["shard"]).read_bytes()
    assert _gen(tmp_path / "other", seed=12)["content_hash"] != m1["content_hash"]


@pytest.mark.slow
def test_ray_executor_same_content_hash(tmp_path):
    pytest.importorskip("ray")
    m1 = _gen(tmp_path / "local", episodes=4)
    mr = _gen(tmp_path / "ray", episodes=4, workers=2, executor="ray")
    assert mr["executor"] == "ray" and mr["complete"]
    assert mr["content_hash"] == m1["content_hash"]


def test_failed_episode_reported_and_run_goes_on(tmp_path, monkeypatch, capsys):
    bad = episode_seed(11, 2)
    monkeypatch.setenv("EPGSIM_FAKE_FAIL_SEEDS", str(bad))
    m = _gen(tmp_path / "d", episodes=5)
    err = capsys.readouterr().err
    assert "episode 2" in err and str(bad) in err and "simulated simulator error" in err
    assert [f["episode"] for f in m["failed"]] == [2] and m["failed"][0]["seed"] == bad
    assert "simulated simulator error" in m["failed"][0]["error"] and not m["complete"]
    assert [e["episode"] for e in m["episodes"]] == [0, 1, 3, 4]
    assert not (tmp_path / "d" / "shards" / shard_name(2)).exists()
    # a rerun retries the failed episode only
    monkeypatch.delenv("EPGSIM_FAKE_FAIL_SEEDS")
    m2 = _gen(tmp_path / "d", episodes=5)
    assert m2["complete"] and m2["episodes_resumed"] == 4
    assert m2["content_hash"] == _gen(tmp_path / "ref", episodes=5)["content_hash"]


@pytest.mark.slow
def test_crashed_worker_process_is_isolated(tmp_path, monkeypatch, capsys):
    bad = episode_seed(11, 1)
    monkeypatch.setenv("EPGSIM_FAKE_CRASH_SEEDS", str(bad))
    m = _gen(tmp_path / "d", episodes=4, workers=2)
    assert [f["episode"] for f in m["failed"]] == [1] and "died" in m["failed"][0]["error"]
    assert [e["episode"] for e in m["episodes"]] == [0, 2, 3]
    assert f"seed {bad}" in capsys.readouterr().err


def test_bad_arguments(tmp_path):
    with pytest.raises(UserError, match="executor"):
        _gen(tmp_path / "x", executor="dask")
    with pytest.raises(UserError, match="episodes"):
        _gen(tmp_path / "x", episodes=0)
    with pytest.raises(UserError, match="manifest"):
        load_manifest(tmp_path / "nothing")


def test_ray_missing_gives_user_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(UserError, match=r"pip install 'epgsim\[ray\]'"):
        _gen(tmp_path / "x", executor="ray")


_CHILD = """
import sys
sys.path.insert(0, {tests!r})
import test_generate as t
t._gen({out!r}, episodes={n}, workers=2)
"""


@pytest.mark.slow
def test_resume_after_sigkill(tmp_path):
    n = 10
    out = tmp_path / "killed"
    env = {**os.environ, "EPGSIM_FAKE_SLEEP": "0.3"}
    child = subprocess.Popen([sys.executable, "-c", _CHILD.format(tests=str(TESTS_DIR), out=str(out), n=n)],
                             env=env, process_group=0, stderr=subprocess.PIPE)
    shards = out / "shards"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and child.poll() is None:
            if len(list(shards.glob("episode-*.npz"))) >= 3:
                break
            time.sleep(0.02)
    finally:
        os.killpg(child.pid, signal.SIGKILL)  # the driver and its workers, no cleanup
        _, err = child.communicate()
    assert child.returncode == -signal.SIGKILL, err.decode()[-2000:]
    kept = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in shards.glob("episode-*.npz")}
    assert 3 <= len(kept) < n and not (out / MANIFEST_NAME).exists()
    # what an interrupted writer may leave: a temporary file and a partial shard
    missing = sorted(set(shard_name(i) for i in range(n)) - set(kept))
    (shards / f".{missing[0]}.abcd.tmp").write_bytes(b"partial")
    write_shard(shards / missing[1], make_windows(1), {})
    (shards / missing[1]).write_bytes((shards / missing[1]).read_bytes()[:100])

    m = _gen(out, episodes=n, workers=1)
    ref = _gen(tmp_path / "ref", episodes=n)
    assert m["complete"] and m["content_hash"] == ref["content_hash"]
    assert m["episodes_resumed"] == len(kept)
    assert not list(shards.glob("*.tmp"))
    now = {name: ((shards / name).stat().st_ino, (shards / name).stat().st_mtime_ns) for name in kept}
    assert now == kept  # the finished shards were not rewritten
    for i in range(n):
        assert (shards / shard_name(i)).read_bytes() == (tmp_path / "ref" / "shards" / shard_name(i)).read_bytes()


def test_shards_of_another_scenario_are_redone(tmp_path, capsys):
    m = _gen(tmp_path / "d", episodes=3)
    other = SCENARIO.model_copy(update={"duration_s": 30.0})
    m2 = generate(other, "x.yaml", tmp_path / "d", 3, 11, episode_fn=fake_episode, progress=False)
    assert m2["episodes_resumed"] == 0 and m2["scenario_hash"] != m["scenario_hash"]
    assert "redoing episode 0" in capsys.readouterr().err


@pytest.mark.parametrize("change, message", [
    (lambda m: m.update(episodes=5), "episodes: input should be a valid list"),
    (lambda m: m["episodes"][0].update(shard=None), "episodes[0].shard: input should be a valid string"),
    (lambda m: m["episodes"][1].update(shard="../outside.npz"), "episodes[1].shard: string should match pattern"),
    (lambda m: m["episodes"][1].update(shard="/etc/passwd"), "episodes[1].shard: string should match pattern"),
    (lambda m: m["episodes"][0].update(windows="3"), "episodes[0].windows: input should be a valid integer"),
])
def test_a_damaged_manifest_is_one_message(tmp_path, change, message):
    from epgsim.data.dataset import open_windows

    _gen(tmp_path / "a", episodes=2)
    f = tmp_path / "a" / MANIFEST_NAME
    m = json.loads(f.read_text())
    change(m)
    f.write_text(json.dumps(m))
    with pytest.raises(UserError) as e:
        open_windows(tmp_path / "a")
    assert str(e.value).startswith(f"{f}: {message}")


def test_a_manifest_with_duplicate_keys_or_nan_is_refused(tmp_path):
    _gen(tmp_path / "a", episodes=1)
    f = tmp_path / "a" / MANIFEST_NAME
    text = f.read_text()
    f.write_text(text.replace('"content_hash"', '"total_windows": NaN, "content_hash"', 1))
    with pytest.raises(UserError, match="not a valid manifest .not standard JSON: NaN"):
        load_manifest(f)
    f.write_text(text.replace('"content_hash"', '"scenario": "x", "content_hash"', 1))
    with pytest.raises(UserError, match="duplicate key 'scenario'"):
        load_manifest(f)
