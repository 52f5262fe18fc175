"""`epgsim bench run --backends A,B`: one scenario on several backends, runs in turns, medians per
backend and their ratios to the first; the option's errors. `epgsim run` itself is replaced by a
stub (`_run_once`), so nothing is simulated."""

import json

import pytest

import epgsim.bench.speed as S
from epgsim.cli import main

SCENARIO = "scenarios/us101_onramp.yaml"


def test_backends_run_in_turns_with_medians_and_ratios(tmp_path, monkeypatch):
    scenario = tmp_path / "road.yaml"
    scenario.write_text((S.SCENARIO_DIR / "us101_onramp.yaml").read_text())
    walls = {"sumo": iter([10.0, 12.0, 11.0]), "highway_env": iter([16.0, 15.0, 30.0])}
    seen = []

    def run_once(path, out, workers, seconds):
        backend = path.name.split(".")[2].split("-")[0]  # .road.BACKEND-PID.yaml
        assert path.parent == tmp_path and S.load_scenario(path).backend == backend
        seen.append((backend, workers, seconds))
        wall = next(walls[backend])
        return wall, {"wall_s": wall - 2.0, "decisions": 25 if backend == "sumo" else 26, "x": 1, "cpu_s": 2 * wall}

    monkeypatch.setattr(S, "_run_once", run_once)
    r = S.bench_run(scenario, repeats=3, workers=2, backends=["sumo", "highway_env"], seconds=20.0, log=lambda _: None)
    assert seen == [("sumo", 2, 20.0), ("highway_env", 2, 20.0)] * 3
    assert r["order"] == ["sumo", "highway_env"] * 3 and r["duration_s"] == 20.0 and r["repeats"] == 3
    assert r["backends"]["sumo"] == {"wall_s": [10.0, 12.0, 11.0], "median_wall_s": 11.0,
                                     "closed_loop_s": [8.0, 10.0, 9.0], "median_closed_loop_s": 9.0,
                                     "cpu_s": [20.0, 24.0, 22.0], "median_cpu_s": 22.0,
                                     "decisions": 25, "identical_summaries": True}
    assert r["backends"]["highway_env"]["median_wall_s"] == 16.0
    assert r["ratios"] == {"highway_env/sumo": {"median_wall_s": 1.455, "median_closed_loop_s": 1.556,
                                                "median_cpu_s": 1.455, "decisions": 1.04}}
    assert set(r["host_load_average_1min"]) == {"before", "after"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["road.yaml"]  # the twins are gone


def test_one_backend_keeps_the_single_form(tmp_path, monkeypatch):
    monkeypatch.setattr(S, "_run_once", lambda path, out, workers, seconds: (5.0, {"wall_s": 4.0, "decisions": 3}))
    r = S.bench_run(SCENARIO, repeats=1, log=lambda _: None)
    assert r["median_wall_s"] == 5.0 and r["median_closed_loop_s"] == 4.0 and r["duration_s"] == 60
    assert "backends" not in r and r["identical_summaries"] is True


def _run(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


@pytest.mark.parametrize("text", ["sumo,sumo", "sumo,carla", ","])
def test_bad_backends_are_one_clear_error(text, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(S, "_run_once", lambda *a: pytest.fail("measured"))
    rc, stdout, err = _run(["bench", "run", "--backends", text, "--json", str(tmp_path / "r.json")], capsys)
    assert rc == 2 and stdout == "" and "Traceback" not in err
    assert err == f"error: --backends: distinct comma-separated names of sumo, highway_env, got {text!r}\n"


def test_cli_passes_backends_and_seconds_and_prints_the_ratio(tmp_path, capsys, monkeypatch):
    import epgsim.bench as B

    got = {}

    def measure(file, repeats, workers, log, **more):
        got.update(more, file=file)
        m = {"median_wall_s": 10.0, "median_closed_loop_s": 8.0, "decisions": 25, "identical_summaries": True}
        return {"duration_s": 20.0, "backends": {"sumo": m, "highway_env": {**m, "median_wall_s": 14.0}},
                "ratios": {"highway_env/sumo": {"median_wall_s": 1.4}}}

    monkeypatch.setattr(B, "bench_run", measure)
    out = tmp_path / "r.json"
    rc, stdout, _ = _run(["bench", "run", "--backends", "sumo, highway_env", "--seconds", "20", "--json", str(out)],
                         capsys)
    assert rc == 0 and got == {"file": SCENARIO, "backends": ["sumo", "highway_env"], "seconds": 20.0}
    assert stdout.splitlines()[2] == "highway_env/sumo: 1.40 x the wall time for 20 s of scenario"
    assert json.loads(out.read_text())["ratios"]["highway_env/sumo"]["median_wall_s"] == 1.4
