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
    kill their process, EPGSIM_FAKE_INTERRUPT_SEEDS seeds that raise KeyboardInterrupt (Ctrl-C)."""
    delay = float(os.environ.get("EPGSIM_FAKE_SLEEP", "0") or 0)
    if delay:
        time.sleep(delay)
    if str(seed) in os.environ.get("EPGSIM_FAKE_INTERRUPT_SEEDS", "").split(","):
        raise KeyboardInterrupt
    if str(seed) in os.environ.get("EPGSIM_FAKE_CRASH_SEEDS", "").split(","):
        os._exit(3)
    if str(seed) in os.environ.get("EPGSIM_FAKE_FAIL_SEEDS", "").split(","):
        raise RuntimeError(f"simulated simulator error (seed {seed})")
    return make_windows(seed, scene_id=f"{scenario.name}-{seed}")


def other_fake_episode(scenario, seed):
    """Another episode function (the same windows: only its name differs)."""
    return fake_episode(scenario, seed)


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
    assert 3 <= len(kept) < n
    # the folder says the generation did not finish, and a reader says so
    marker = json.loads((out / MANIFEST_NAME).read_text())
    assert marker["in_progress"] is True and marker["complete"] is False and marker["episodes"] == []
    _assert_unfinished(out)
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


# --------------------------------------------------------------------------------------------
# an output directory that is not this dataset's


def _assert_unfinished(out):
    from epgsim.data.dataset import open_windows

    for read in (open_windows, load_manifest):
        with pytest.raises(UserError) as e:
            read(out)
        assert str(e.value).startswith(f"{out}: generation did not finish (rerun the same command to resume")


def _snapshot(d):
    """Every path under ``d`` with its bytes and mtime: what "untouched" means."""
    return {str(p.relative_to(d)): (p.read_bytes(), p.stat().st_mtime_ns) if p.is_file() else None
            for p in sorted(d.rglob("*"))}


OTHER_SCENARIO = SCENARIO.model_copy(update={"duration_s": 30.0})
RENAMED_SCENARIO = parse_scenario({"name": "other", "backend": "sumo", "seed": 3})


@pytest.mark.parametrize("kw, differs", [
    ({"seed": 12}, "another base seed (11, not 12)"),
    ({"scenario": OTHER_SCENARIO},
     f"another version of scenario 'fake' (hash {SCENARIO.content_hash()[:12]}, not {OTHER_SCENARIO.content_hash()[:12]})"),
    ({"scenario": RENAMED_SCENARIO}, "another scenario ('fake', not 'other')"),
    ({"episode_fn": other_fake_episode},
     "another episode function (test_generate:fake_episode, not test_generate:other_fake_episode)"),
    ({"episodes": 3}, "4 episodes (not 3; --episodes 4 or more resumes or extends it)"),
    ({"seed": 12, "episodes": 2}, "another base seed (11, not 12) and 4 episodes (not 2;"),
])
def test_a_dataset_of_other_settings_is_refused_untouched(tmp_path, kw, differs):
    d = tmp_path / "d"
    _gen(d, episodes=4)
    before = _snapshot(d)
    args = {"episodes": 4, "seed": 11, "episode_fn": fake_episode, "scenario": SCENARIO, **kw}
    with pytest.raises(UserError) as e:
        generate(args["scenario"], "x.yaml", d, args["episodes"], args["seed"],
                 episode_fn=args["episode_fn"], progress=False)
    msg = str(e.value)
    assert msg.startswith(f"{d}: a dataset of {differs}"), msg
    assert msg.endswith(": use another --out, or --overwrite to replace it whole")
    assert _snapshot(d) == before  # not a byte written, not a shard removed
    assert load_manifest(d)["complete"]


def test_the_same_settings_resume_and_more_episodes_extend(tmp_path):
    d = tmp_path / "d"
    m = _gen(d, episodes=4)
    again = _gen(d, episodes=4, workers=1)
    assert again["episodes_resumed"] == 4 and again["content_hash"] == m["content_hash"]
    more = _gen(d, episodes=6)
    assert more["episodes_resumed"] == 4 and more["complete"]
    assert more["content_hash"] == _gen(tmp_path / "ref", episodes=6)["content_hash"]


def test_overwrite_replaces_a_dataset_whole_and_only_its_own_files(tmp_path):
    d = tmp_path / "d"
    _gen(d, episodes=4)
    (d / "notes.txt").write_text("mine")
    (d / "shards" / "keep.me").write_text("mine too")
    m = _gen(d, episodes=2, seed=12, overwrite=True)
    assert m["base_seed"] == 12 and m["complete"] and m["episodes_resumed"] == 0
    assert m["content_hash"] == _gen(tmp_path / "ref", episodes=2, seed=12)["content_hash"]
    assert sorted(p.name for p in (d / "shards").iterdir()) == [shard_name(0), shard_name(1), "keep.me"]
    assert (d / "notes.txt").read_text() == "mine" and (d / "shards" / "keep.me").read_text() == "mine too"
    assert load_manifest(d) == m


def test_a_directory_with_other_files_is_refused_unless_overwrite(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "results.json").write_text("{}")
    (d / "a").mkdir()
    with pytest.raises(UserError) as e:
        _gen(d, episodes=2)
    assert str(e.value) == (f"{d}: not empty and not an epgsim dataset (no manifest.json; holds a, results.json): "
                            f"use another --out, or --overwrite to generate into it (its other files are left alone)")
    assert sorted(p.name for p in d.iterdir()) == ["a", "results.json"]  # nothing created
    m = _gen(d, episodes=2, overwrite=True)
    assert m["complete"] and (d / "results.json").read_text() == "{}" and (d / "a").is_dir()
    assert _gen(d, episodes=2)["episodes_resumed"] == 2  # a dataset now: the same command resumes it
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _gen(empty, episodes=1)["complete"]  # an empty directory is fine


def test_a_damaged_manifest_is_refused_unless_overwrite(tmp_path):
    d = tmp_path / "d"
    _gen(d, episodes=2)
    (d / MANIFEST_NAME).write_text("{")
    with pytest.raises(UserError, match=r"manifest.json: not a valid manifest .*: use another --out, or --overwrite"):
        _gen(d, episodes=2)
    assert _gen(d, episodes=2, overwrite=True)["complete"]


def test_shards_without_a_manifest(tmp_path, capsys):
    """A directory of this layout without a manifest (an older epgsim killed): its shards
    must be of these settings -- resumed if so, refused if not."""
    d = tmp_path / "d"
    m = _gen(d, episodes=3)
    (d / MANIFEST_NAME).unlink()
    with pytest.raises(UserError) as e:
        _gen(d, episodes=3, seed=12)
    assert str(e.value).startswith(f"{d}: holds shards of another dataset and no manifest.json "
                                   f"(shards/{shard_name(0)}: another base seed (episode seed")
    assert not (d / MANIFEST_NAME).exists() and len(list((d / "shards").iterdir())) == 3
    again = _gen(d, episodes=3)
    assert again["episodes_resumed"] == 3 and again["content_hash"] == m["content_hash"]


def test_a_stray_shard_of_a_matching_dataset_is_redone(tmp_path, capsys):
    d = tmp_path / "d"
    m = _gen(d, episodes=3)
    _gen(tmp_path / "e", episodes=3, seed=12)
    (d / "shards" / shard_name(1)).write_bytes((tmp_path / "e" / "shards" / shard_name(1)).read_bytes())
    again = _gen(d, episodes=3)
    assert again["episodes_resumed"] == 2 and again["content_hash"] == m["content_hash"]
    assert "redoing episode 1" in capsys.readouterr().err


def test_cli_refuses_another_dataset_and_overwrite_replaces_it(tmp_path, monkeypatch, capsys):
    import epgsim.data.generate as G
    from epgsim.cli import main

    monkeypatch.setattr(G, "_default_episode_fn", lambda: fake_episode)
    f = tmp_path / "fake.yaml"
    f.write_text("name: fake\nbackend: sumo\nseed: 3\n")
    d = tmp_path / "d"

    def cli(*args):
        with pytest.raises(SystemExit) as e:
            main(["generate", str(f), "--out", str(d), "--episodes", "2", *args])
        return e.value.code

    assert cli("--seed", "11") == 0
    before = _snapshot(d)
    capsys.readouterr()
    assert cli("--seed", "12") == 2
    err = capsys.readouterr().err
    assert err == (f"error: {d}: a dataset of another base seed (11, not 12): use another --out, or "
                   f"--overwrite to replace it whole\n")
    assert _snapshot(d) == before
    assert cli("--seed", "11") == 0  # the same command: resumed, nothing redone
    assert load_manifest(d)["episodes_resumed"] == 2
    assert cli("--seed", "12", "--overwrite") == 0
    assert load_manifest(d)["base_seed"] == 12


def test_an_interrupted_generation_says_so_and_resumes(tmp_path, monkeypatch):
    d = tmp_path / "d"
    monkeypatch.setenv("EPGSIM_FAKE_INTERRUPT_SEEDS", str(episode_seed(11, 2)))
    with pytest.raises(KeyboardInterrupt):
        _gen(d, episodes=4)
    marker = json.loads((d / MANIFEST_NAME).read_text())
    assert marker["in_progress"] is True and not marker["complete"] and marker["base_seed"] == 11
    assert len(list((d / "shards").glob("episode-*.npz"))) == 2
    _assert_unfinished(d)
    with pytest.raises(UserError, match="generation did not finish"):
        load_manifest(d / MANIFEST_NAME)
    # another setting is still refused while it is unfinished; the same command resumes it
    with pytest.raises(UserError, match="another base seed"):
        _gen(d, episodes=4, seed=12)
    monkeypatch.delenv("EPGSIM_FAKE_INTERRUPT_SEEDS")
    m = _gen(d, episodes=4)
    assert m["complete"] and m["episodes_resumed"] == 2 and "in_progress" not in m
    assert m["content_hash"] == _gen(tmp_path / "ref", episodes=4)["content_hash"]


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has ended; only its exit status is left


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_end_when_their_driver_is_killed(tmp_path):
    out = tmp_path / "killed"
    env = {**os.environ, "EPGSIM_FAKE_SLEEP": "60"}  # the workers are busy in an episode
    child = subprocess.Popen([sys.executable, "-c", _CHILD.format(tests=str(TESTS_DIR), out=str(out), n=4)],
                             env=env, process_group=0, stderr=subprocess.PIPE)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and child.poll() is None and len(workers) < 2:
            workers = [p for p in _children(child.pid) if "spawn_main" in _cmdline(p)]
            time.sleep(0.05)
        assert len(workers) == 2, (child.poll(), workers)
        time.sleep(1.0)  # past their initializer: busy in the episode
        os.kill(child.pid, signal.SIGKILL)  # the driver only
        child.wait(timeout=10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.05)
        assert not [p for p in workers if _alive(p)], "worker processes outlived their driver"
    finally:
        try:
            os.killpg(child.pid, signal.SIGKILL)  # whatever is left of the group (old code: the workers)
        except ProcessLookupError:
            pass
        child.communicate()
    _assert_unfinished(out)
