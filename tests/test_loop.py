"""The closed loop: user planners, and `epgsim run` / `epgsim compare` end to end."""

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from epgsim.errors import UserError
from epgsim.predict import checkpoint as ck
from epgsim.predict.model import EPGMGCN, ModelConfig
from epgsim.scenario import parse_scenario
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry
from planners.base import check_plans, load_planner

TESTS = Path(__file__).resolve().parent
BASE = {"name": "t", "backend": "sumo"}
#: a short closed loop on a small SUMO road with a bottleneck, 3 plans
TINY_RUN = {
    "name": "tiny_run", "backend": "sumo", "seed": 2, "duration_s": 9,
    "road": {"type": "straight", "lanes": 3, "length_m": 800,
             "bottleneck": {"start_x_m": 650, "length_m": 100, "speed_limit_mps": 9.0}},
    "traffic": {"demand_vph_per_lane": [1800, 1900, 2000], "warmup_s": 40,
                "mix": {"car": 0.8, "truck": 0.15, "motorcycle": 0.05}},
    "ego": {"lane": 1, "start_x_m": 350},
    "plans": [{"name": "keep", "kind": "keep"}, {"name": "decelerate", "kind": "decelerate"},
              {"name": "change_left", "kind": "change_left"}],
}


def test_user_planner_loaded_and_checked():
    sc = parse_scenario(BASE)
    sys.path.insert(0, str(TESTS))
    try:
        p = load_planner("user_planners:TwoPlans", sc)
        ego = EgoState(x_m=0.0, y_m=5.55, speed_mps=20.0, lane=2)
        plans = check_plans(p.propose(None, ego, RoadGeometry(5, 3.7), EgoLimits()), "user_planners:TwoPlans")
        assert [q.name for q in plans] == ["keep", "decelerate"]
        for spec, msg in [("user_planners:NoPropose", "has no method propose"),
                          ("user_planners:WrongSignature", "must take (self, window, ego, road, limits[, traffic])"),
                          ("user_planners:WrongSixth", "must take (self, window, ego, road, limits[, traffic])"),
                          ("user_planners:Missing", "has no class 'Missing'"),
                          ("no_such_module_xyz:P", "cannot import module")]:
            with pytest.raises(UserError, match=re.escape(msg)):
                load_planner(spec, sc)
        junk = load_planner("user_planners:ReturnsJunk", sc)
        with pytest.raises(UserError, match="non-empty list"):
            check_plans(junk.propose(None, ego, RoadGeometry(5, 3.7), EgoLimits()), "user_planners:ReturnsJunk")
    finally:
        sys.path.remove(str(TESTS))


def test_library_planner_unknown_plan_name():
    with pytest.raises(UserError, match="unknown plan"):
        load_planner(None, parse_scenario(BASE), ["keep", "fly"])


@pytest.mark.slow
def test_run_and_compare_smoke(tmp_path):
    torch.manual_seed(0)
    cfg = ModelConfig(hidden=8)
    ck.save(tmp_path / "m.pt", EPGMGCN(cfg), cfg, {"model_name": "epg_mgcn"})
    scenario = {**TINY_RUN, "predictor": {"checkpoint": str(tmp_path / "m.pt")}}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(scenario))
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "epgsim.cli", "run", str(f), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert not (out / "INCOMPLETE").exists()  # the marker of an unfinished run is gone
    assert set(s["selectors"]) == {"epg_mgcn", "cv", "keep", "oracle"}
    for sel in s["selectors"].values():
        assert {"collisions", "ttc_violations", "progress_m", "regret"} <= set(sel)
        assert sel["progress_m"] > 0
    assert s["selectors"]["oracle"]["regret"] == 0.0
    assert set(s["counterfactual"]) == {"epg_mgcn", "cv"} and s["counterfactual"]["cv"]["ade"] > 0
    for c in s["counterfactual"].values():
        assert c["fde"] > c["ade"] > 0 and set(c["by_plan"]) == {"keep", "decelerate", "change_left"}
        assert "plan_effect_error" not in c["by_plan"]["keep"] and "plan_effect_error" in c["by_plan"]["decelerate"]
        assert "car" in c["plan_effect_by_category"] and "car" in c["fde_by_category"]
    assert s["ego_path_max_deviation_m"] < 0.3
    rows = list(csv.DictReader((out / "decisions.csv").open()))
    assert len(rows) == 3 * s["decisions"] and {r["plan"] for r in rows} == {"keep", "decelerate", "change_left"}
    for fig in ("what_if.png", "error_vs_horizon.png", "safety_timeline.png"):
        assert (out / fig).stat().st_size > 1000
    assert "selector" in p.stdout and "what-if" in p.stdout

    c = subprocess.run([sys.executable, "-m", "epgsim.cli", "compare", str(f), "--at", "4", "--plans", "keep,decelerate",
                        "--out", str(tmp_path / "cmp")], capture_output=True, text=True, timeout=300)
    assert c.returncode == 0, c.stderr
    assert (tmp_path / "cmp" / "what_if.png").is_file()
    assert "decelerate" in c.stdout and "change_left" not in c.stdout
    bad = subprocess.run([sys.executable, "-m", "epgsim.cli", "compare", str(f), "--at", "4", "--plans", "keep,fly"],
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "unknown plan" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_closed_loop_same_result_with_worker_processes(tmp_path, monkeypatch):
    from epgsim.closedloop import closed_loop
    from epgsim.predict.base import ConstantVelocityPredictor

    sc = parse_scenario({**TINY_RUN, "seed": 4, "duration_s": 10})  # 3 decision times
    planner = load_planner(None, sc)
    import tempfile

    # SUMO work directories go to a folder of this test's own (the worker processes inherit it),
    # so that other epgsim processes on the machine do not change what it counts
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the spawned root processes
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # this one and its forks
    workdirs = lambda: set(Path(tempfile.gettempdir()).glob("epgsim-sumo-*"))  # noqa: E731
    before = workdirs()
    loaded = []

    def loader():  # predictors may also come as a loader, called once while a worker warms up
        loaded.append(len(workdirs()))  # the warming worker's SUMO work directory is there now
        return {"cv": ConstantVelocityPredictor().predict}

    runs = [closed_loop(sc, 4, planner, "library", {"cv": ConstantVelocityPredictor().predict},
                        ("cv", "keep", "oracle"), workers=1),
            closed_loop(sc, 4, planner, "library", loader, ("cv", "keep", "oracle"), workers=2)]
    assert len(loaded) == 1 and loaded[0] >= 1  # called once; the work directories are counted where they are
    a, b = runs
    assert len(a.decisions) == len(b.decisions) >= 3
    for da, db in zip(a.decisions, b.decisions):
        assert da.t_s == db.t_s and da.chosen == db.chosen
        assert np.array_equal(da.true, db.true) and np.array_equal(da.scores["true"], db.scores["true"])
    for sel in ("cv", "keep", "oracle"):
        xa = np.array([s.xy[s.ego_index] for s in a.trajectories[sel]])
        xb = np.array([s.xy[s.ego_index] for s in b.trajectories[sel]])
        assert np.array_equal(xa, xb) and len(xa) == 51
    assert workdirs() == before  # every handle closed: the work directories are gone


def _cv_scenes(x0: dict[int, tuple[float, float, float]], n: int = 16) -> list:
    """n Scenes 0.2 s apart of cars at constant speed: id -> (x0 [m], y [m], speed [m/s]); id 0 is the ego."""
    from epgsim.sim.base import Scene

    ids = np.array(sorted(x0), np.int64)
    out = []
    for k in range(n):
        t = 0.2 * k
        xy = np.array([[x0[i][0] + x0[i][2] * t, x0[i][1]] for i in ids])
        vel = np.array([[x0[i][2], 0.0] for i in ids])
        out.append(Scene(t=round(t, 6), ids=ids, category=np.zeros(len(ids), np.int8), xy=xy, velocity=vel,
                         heading=np.zeros(len(ids)), size=np.tile([4.0, 2.0], (len(ids), 1)),
                         lane=np.zeros(len(ids), np.int16)))
    return out


def test_perceived_traffic_and_vehicles_outside_the_window():
    """At t = 3 s: ego (id 0, 20 m/s) at x = 60 m; car 1 20 m ahead (in the +/-27.4 m window),
    car 2 (15 m/s) 35 m ahead (perceived, outside the window), car 3 100 m ahead (not perceived)."""
    from epgsim.closedloop import current_window
    from epgsim.perception import OutsideWindow, perceived_traffic

    scenes = _cv_scenes({0: (0.0, 1.85, 20.0), 1: (20.0, 1.85, 20.0), 2: (50.0, 1.85, 15.0), 3: (100.0, 1.85, 20.0)})
    sc = parse_scenario(BASE)
    w = current_window(scenes, sc)
    assert w.ids.tolist() == [0, 1]
    traffic = perceived_traffic(scenes[-1])
    assert traffic.ids.tolist() == [1, 2] and traffic.ego_id == -1
    out = OutsideWindow.of(w, traffic)
    assert out.ids.tolist() == [2]
    # local frame: origin at the ego now; car 2 at 50 + 15 * 3 = 95 m, 35 m ahead
    np.testing.assert_allclose(out.xy0, [[35.0, 0.0]])
    np.testing.assert_allclose(out.future[0, :, 0], 35.0 + 15.0 * 0.2 * np.arange(1, 26))
    np.testing.assert_allclose(out.future[0, :, 1], 0.0)


def test_predicted_safety_sees_a_stopped_car_outside_the_window():
    """A stopped car 41 m ahead of the ego (20 m/s, 'keep' for 5 s = 100 m): outside the
    predictors' window, but perceived; the predicted safety check must report the collision."""
    from epgsim.closedloop import current_window, predicted_safety
    from epgsim.perception import OutsideWindow, perceived_traffic

    scenes = _cv_scenes({0: (0.0, 1.85, 20.0), 2: (101.0, 1.85, 0.0)})
    w = current_window(scenes, parse_scenario(BASE))
    assert w.ids.tolist() == [0]  # the stopped car is 41 m ahead now: not in the window
    plan = np.stack([20.0 * 0.2 * np.arange(1, 26), np.zeros(25)], -1)[None]  # (1, 25, 2) local
    pred = {"p": plan[:, None]}  # (K=1, N=1, F, 2): the ego only
    blind = predicted_safety(w, plan, pred)["p"][0]
    assert not blind.collided and blind.min_gap_m == np.inf
    seen = predicted_safety(w, plan, pred, OutsideWindow.of(w, perceived_traffic(scenes[-1])))["p"][0]
    # bumper gap 41 - 4 = 37 m closes at 20 m/s: contact after 1.85 s, overlap from 2.0 s, a
    # rear-end into the car ahead: the ego's fault
    assert seen.collided and seen.at_fault_collision
    assert seen.collision_time_s == pytest.approx(2.0)
    assert seen.min_ttc_s == 0.0


def test_planner_with_traffic_keyword_gets_the_perceived_traffic():
    from epgsim.closedloop import current_window
    from epgsim.sim.ego import EgoState
    from planners.base import takes_traffic

    sys.path.insert(0, str(TESTS))
    try:
        sc = parse_scenario(BASE)
        p = load_planner("user_planners:TrafficAware", sc)
        assert takes_traffic(p) and not takes_traffic(load_planner("user_planners:TwoPlans", sc))
        assert takes_traffic(load_planner(None, sc))
    finally:
        sys.path.remove(str(TESTS))
    # the library planner: a car at 10 m/s 40 m ahead, seen only in the perceived traffic, caps 'keep'
    from epgsim.perception import perceived_traffic
    scenes = _cv_scenes({0: (0.0, 1.85, 20.0), 2: (70.0, 1.85, 10.0)})
    w = current_window(scenes, sc)
    ego = EgoState(x_m=60.0, y_m=1.85, speed_mps=20.0, lane=0)
    lib = load_planner(None, sc, ["keep"])
    blind = lib.propose(w, ego, RoadGeometry(5, 3.7), EgoLimits())[0]
    capped = lib.propose(w, ego, RoadGeometry(5, 3.7), EgoLimits(), traffic=perceived_traffic(scenes[-1]))[0]
    lead_x = 100.0 + 10.0 * 0.2 * np.arange(1, 26)
    assert (blind.future[:, 0] > lead_x).any()  # drives through the slower car
    assert (lead_x - capped.future[:, 0] > 5.0).all() and capped.speed[-1] < 12.0


@pytest.mark.slow
def test_training_branches_play_the_closed_loops_plans():
    """generation.branch_plans = library: at every decision one planned window per plan of the
    scenario, all with the main line's history, the ego's future the plan as the loop realises it."""
    from epgsim.data.episodes import run_episode

    sc = parse_scenario({**TINY_RUN, "generation": {"branch_plans": "library", "decision_period_s": 1.0,
                                                    "other_egos_radius_m": 0.0, "vary_traffic": False,
                                                    "planned_share": 0.0}})  # main line: natural driving
    windows = run_episode(sc, 3)
    branches = [w for w in windows if w.source == "branch"]
    # 9 s at 5 Hz: decisions at steps 15 and 20 (3 s of history, 5 s of future left), 3 plans each
    assert len(branches) == 2 * 3 and all(w.kind == "planned" for w in branches)
    for d in range(2):
        keep, dec, left = branches[3 * d:3 * d + 3]
        for w in (dec, left):
            assert np.array_equal(w.history, keep.history) and np.array_equal(w.ids, keep.ids)
        ego = lambda w: w.future[0]  # noqa: E731  (local frame: origin at the ego now)
        assert np.abs(ego(keep)[:, 1]).max() < 1e-6  # keep stays in its lane
        assert ego(left)[-1, 1] == pytest.approx(3.7, abs=0.05)  # one lane to the left within 5 s
        assert ego(dec)[-1, 0] < ego(keep)[-1, 0] - 5.0


def test_closed_loop_hands_the_perceived_traffic_to_the_planner():
    """A planner whose propose takes ``traffic`` gets, at the decision, exactly
    `perceived_traffic` of the current scene; one without it is called without."""
    from epgsim.closedloop import counterfactual_step, run_backend
    from epgsim.perception import perceived_traffic
    from epgsim.predict.base import ConstantVelocityPredictor
    from planners.library import Plan, realise

    seen = []

    class Spy:
        def propose(self, window, ego, road, limits, traffic=None):
            seen.append(traffic)
            return [realise(Plan.of("keep"), ego, road, limits, traffic=traffic)]

    sc = parse_scenario(TINY_RUN)
    backend = run_backend(sc)
    try:
        scenes = [backend.reset(2)]
        for _ in range(15):
            scenes.append(backend.step())
        d = counterfactual_step(backend, scenes, sc, Spy(), "spy", {"cv": ConstantVelocityPredictor().predict})
    finally:
        backend.close()
    want = perceived_traffic(scenes[-1])
    assert len(seen) == 1 and seen[0] is not None and len(want) > 0
    assert np.array_equal(seen[0].ids, want.ids) and np.array_equal(seen[0].xy, want.xy)
    assert d.plan_names == ("keep",)


def test_chosen_violation_avoidable_only_when_a_safe_plan_existed():
    from types import SimpleNamespace

    from epgsim.closedloop.report import chosen_violation

    def row(ttc, collided=False):
        return SimpleNamespace(min_ttc_s=ttc, collided=collided)

    assert chosen_violation([row(0.5), row(2.0)], 0) == (True, True)  # plan 1 was safe
    assert chosen_violation([row(0.5), row(0.9)], 0) == (True, False)  # nothing was safe
    assert chosen_violation([row(0.5), row(float("inf"), collided=True)], 0) == (True, False)
    assert chosen_violation([row(0.5), row(0.95)], 1) == (False, False)  # 0.95 s meets the bound
    assert chosen_violation([row(0.5), row(0.95)], 0) == (True, True)


def test_aggregate_summaries_over_seeds():
    from epgsim.closedloop.report import aggregate_summaries

    def sel(col, ttc, dec, regret, lost, prog, gap):
        return {"collisions": col, "ttc_violations": ttc, "ttc_violations_avoidable": ttc // 2, "decisions": dec,
                "regret": regret, "regret_score": lost, "progress_m": prog, "min_gap_m": gap}

    a = {"seed": 1, "selectors": {"epg_mgcn": sel(0, 2, 10, 0.2, 0.05, 100.0, 3.0), "keep": sel(1, 1, 10, 0.9, 0.1, 90.0, 5.0)}}
    b = {"seed": 2, "selectors": {"epg_mgcn": sel(1, 0, 30, 0.4, 0.01, 200.0, 1.5), "keep": sel(0, 3, 30, 0.5, 0.2, 80.0, 7.0)}}
    agg = aggregate_summaries([a, b])
    assert agg["runs"] == 2 and agg["seeds"] == [1, 2]
    e, k = agg["selectors"]["epg_mgcn"], agg["selectors"]["keep"]
    assert (e["collisions"], e["ttc_violations"], e["decisions"]) == (1, 2, 40)
    assert (e["ttc_violations_avoidable"], k["ttc_violations_avoidable"]) == (1, 0 + 1)
    assert e["regret"] == pytest.approx((0.2 * 10 + 0.4 * 30) / 40) and e["regret_score"] == pytest.approx(0.02)
    assert e["progress_m"] == 150.0 and e["min_gap_m"] == 1.5
    assert (k["collisions"], k["ttc_violations"], k["min_gap_m"]) == (1, 4, 5.0)
    assert agg["per_run"][1] == {"seed": 2, "epg_mgcn": {"ttc_violations": 0, "ttc_violations_avoidable": 0, "collisions": 1},
                                 "keep": {"ttc_violations": 3, "ttc_violations_avoidable": 1, "collisions": 0}}
    assert "counterfactual" not in agg  # the runs carry none
    cf = lambda ade, e, t, eb, tb: {"m": {"ade": ade, "fde": 2 * ade, "plan_effect_error": e, "true_plan_effect": t,  # noqa: E731
                                          "plan_effect_error_behind": eb, "true_plan_effect_behind": tb}}
    agg = aggregate_summaries([{**a, "counterfactual": cf(1.0, 0.5, 1.0, 1.0, 2.0)},
                               {**b, "counterfactual": cf(2.0, 0.1, 1.0, 0.2, 0.4)}])
    assert agg["counterfactual"]["m"] == {"ade": 1.5, "fde": 3.0, "plan_effect_share": pytest.approx(0.3),
                                          "plan_effect_share_behind": pytest.approx(0.5),
                                          "plan_effect_share_by_category": {}, "plan_effect_share_by_plan": {}}
    # per category and per plan the same way, a part missing from a run or NaN there left out
    nan = float("nan")
    eff = lambda e, t, eb, tb: {"plan_effect_error": e, "true_plan_effect": t,  # noqa: E731
                                "plan_effect_error_behind": eb, "true_plan_effect_behind": tb}
    one, two = cf(1.0, 0.5, 1.0, 1.0, 2.0), cf(2.0, 0.1, 1.0, 0.2, 0.4)
    one["m"]["plan_effect_by_category"] = {"car": {"error": 0.5, "true_effect": 1.0, "error_behind": 1.0, "true_effect_behind": 2.0},
                                           "truck": {"error": 0.3, "true_effect": 0.1, "error_behind": nan, "true_effect_behind": nan}}
    two["m"]["plan_effect_by_category"] = {"car": {"error": 0.1, "true_effect": 1.0, "error_behind": 0.2, "true_effect_behind": 0.4}}
    one["m"]["by_plan"] = {"keep": {"ade": 1.0, "fde": 2.0}, "decelerate": {"ade": 1.0, "fde": 2.0, **eff(0.5, 1.0, 1.0, 2.0)}}
    two["m"]["by_plan"] = {"keep": {"ade": 2.0, "fde": 4.0}, "decelerate": {"ade": 2.0, "fde": 4.0, **eff(0.3, 0.5, nan, nan)}}
    c = aggregate_summaries([{**a, "counterfactual": one}, {**b, "counterfactual": two}])["counterfactual"]["m"]
    assert c["plan_effect_share_by_category"]["car"] == {"all": pytest.approx(0.3), "behind": pytest.approx(0.5)}
    assert c["plan_effect_share_by_category"]["truck"]["all"] == pytest.approx(3.0)
    assert np.isnan(c["plan_effect_share_by_category"]["truck"]["behind"])
    assert c["plan_effect_share_by_plan"] == {"decelerate": {"all": pytest.approx(0.8 / 1.5), "behind": pytest.approx(0.5)}}
    with pytest.raises(ValueError):
        aggregate_summaries([])


def test_regret_all_states_judges_every_selector_at_every_state():
    """Three decisions with predicted scores of both predictors and true scores per plan (keep,
    accelerate, decelerate); each selector's choice is computed at every state, also where it
    did not drive (the third decision is another group's)."""
    from types import SimpleNamespace

    from epgsim.closedloop.report import aggregate_summaries, regret_all_states, regret_all_states_table

    def dec(sels, epg, cv, true):
        return SimpleNamespace(selectors=sels, plan_names=("keep", "accelerate", "decelerate"),
                               scores={"epg_mgcn": np.array(epg), "cv": np.array(cv), "true": np.array(true)})

    ds = [dec(("epg_mgcn", "cv", "oracle"), [0.9, 0.8, 0.1], [0.5, 0.9, 0.1], [0.9, 1.0, 0.5]),  # oracle: accelerate
          dec(("epg_mgcn", "cv"), [0.1, 0.2, 0.9], [0.1, 0.2, 0.9], [0.3, 0.2, 0.8]),  # decelerate
          dec(("keep",), [0.0, 0.9, 0.3], [0.0, 0.3, 0.9], [0.1, 0.9, 0.2])]  # accelerate
    r = regret_all_states(ds)
    assert r["decisions"] == 3
    # epg_mgcn: keep (lost 0.1), decelerate (0), accelerate (0)
    assert r["epg_mgcn"]["differs"] == 1 and r["epg_mgcn"]["regret"] == pytest.approx(1 / 3)
    assert r["epg_mgcn"]["regret_score"] == pytest.approx(0.1 / 3)
    # cv: accelerate (0), decelerate (0), decelerate (lost 0.7)
    assert r["cv"]["differs"] == 1 and r["cv"]["regret_score"] == pytest.approx(0.7 / 3)
    # keep: lost 0.1, 0.5, 0.8
    assert r["keep"]["differs"] == 3 and r["keep"]["regret_score"] == pytest.approx(1.4 / 3)
    assert "cv 1 (0.33, score lost 0.2333)" in regret_all_states_table(r)
    # over runs: counts add up, score lost weighted by each run's decisions
    two = regret_all_states(ds[2:])
    agg = aggregate_summaries([{"seed": 1, "selectors": {}, "regret_all_states": r},
                               {"seed": 2, "selectors": {}, "regret_all_states": two}])["regret_all_states"]
    assert agg["decisions"] == 4 and agg["cv"]["differs"] == 2 and agg["epg_mgcn"]["differs"] == 1
    assert agg["cv"]["regret_score"] == pytest.approx((0.7 + 0.7) / 4)
    assert agg["keep"]["regret"] == pytest.approx(1.0)


@pytest.mark.slow
def test_seeds_command(tmp_path):
    torch.manual_seed(0)
    cfg = ModelConfig(hidden=8)
    ck.save(tmp_path / "m.pt", EPGMGCN(cfg), cfg, {"model_name": "epg_mgcn"})
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump({**TINY_RUN, "predictor": {"checkpoint": str(tmp_path / "m.pt")}}))
    bad = subprocess.run([sys.executable, "-m", "epgsim.cli", "seeds", str(f), "--seeds", "1,x", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--seeds" in bad.stderr and "Traceback" not in bad.stderr
    for args, field in ((["--predictor", "cv=" + str(tmp_path / "m.pt")], "is taken"),
                        (["--predictor", "decisions=" + str(tmp_path / "m.pt")], "is taken"),
                        (["--predictor", "alt=" + str(tmp_path / "none.pt")], "no such checkpoint"),
                        (["--selectors", "epg_mgcn,alt"], "--selectors")):
        bad = subprocess.run([sys.executable, "-m", "epgsim.cli", "seeds", str(f), "--seeds", "1", "--out",
                              str(tmp_path / "o"), *args], capture_output=True, text=True, timeout=120)
        assert bad.returncode == 2 and field in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    assert not (tmp_path / "o").exists()
    # the scenario's checkpoint a second time, as `alt`, with a selector of its own: the same
    # predictions and choices as epg_mgcn's at every state
    out = tmp_path / "seeds"
    p = subprocess.run([sys.executable, "-m", "epgsim.cli", "seeds", str(f), "--seeds", "2,3", "--out", str(out),
                        "--predictor", "alt=" + str(tmp_path / "m.pt"), "--selectors", "epg_mgcn,cv,alt,keep,oracle"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    agg = json.loads((out / "selectors.json").read_text())
    runs = [json.loads((out / f"seed-{s}" / "summary.json").read_text()) for s in (2, 3)]
    assert agg["seeds"] == [2, 3] and [r["seed"] for r in runs] == [2, 3]
    for name in ("epg_mgcn", "cv", "keep", "oracle"):
        assert agg["selectors"][name]["decisions"] == sum(r["selectors"][name]["decisions"] for r in runs)
        assert agg["selectors"][name]["ttc_violations"] == sum(r["selectors"][name]["ttc_violations"] for r in runs)
    assert set(agg["selectors"]) == {"epg_mgcn", "cv", "alt", "keep", "oracle"}
    assert agg["selectors"]["alt"] == agg["selectors"]["epg_mgcn"]
    assert agg["counterfactual"]["alt"] == agg["counterfactual"]["epg_mgcn"] != agg["counterfactual"]["cv"]
    assert agg["regret_all_states"]["alt"] == agg["regret_all_states"]["epg_mgcn"]
    assert runs[0]["counterfactual"]["alt"] == runs[0]["counterfactual"]["epg_mgcn"]
    assert (out / "seed-3" / "decisions.csv").is_file() and "over 2 seeds" in p.stdout and "alt" in p.stdout


def test_the_scenarios_soft_ttc_margin_scores_every_source(monkeypatch):
    """``scoring.ttc_soft_s`` reaches the scores of the predicted and the true futures alike."""
    from epgsim.closedloop import predicted
    from epgsim.closedloop import step as loop
    from epgsim.evaluate.scoring import plan_score
    from epgsim.predict.base import ConstantVelocityPredictor

    seen = []

    def spy(safety, ref, ttc_soft_s=None):
        seen.append(ttc_soft_s)
        return plan_score(safety, ref, ttc_soft_s)

    monkeypatch.setattr(predicted, "plan_score", spy)
    sc = parse_scenario({**TINY_RUN, "scoring": {"ttc_soft_s": 4.0}})
    backend = loop.run_backend(sc)
    try:
        scenes = [backend.reset(2)]
        for _ in range(15):
            scenes.append(backend.step())
        d = loop.counterfactual_step(backend, scenes, sc, load_planner(None, sc), "library",
                                     {"cv": ConstantVelocityPredictor().predict})
    finally:
        backend.close()
    assert seen == [4.0] * (2 * len(d.plan_names))  # every plan, on the predicted and the true futures


@pytest.mark.slow
def test_braking_makes_the_follower_brake_truly_and_in_the_trained_forecast():
    """The braking scene: on the small dense on-ramp road (seed 3, 3 s of `keep`), a
    follower 26 m behind the ego in its lane. One counterfactual step plays keep and
    decelerate (-2 m/s^2) for real and predicts both with the shipped checkpoint: the
    follower's true position at 5 s falls back when the ego brakes, and the trained forecast
    moves it back as well, by a like amount; constant velocity, blind to the plan, does not."""
    from backend_checks import TINY_ONRAMP

    from epgsim.branching import make_runner
    from epgsim.cli.loop_cmds import loop_predictors
    from epgsim.closedloop import counterfactual_step, run_backend
    from epgsim.sim import KEEP

    sc = parse_scenario({**TINY_ONRAMP, "plans": [{"name": "keep", "kind": "keep"},
                                                  {"name": "decelerate", "kind": "decelerate", "accel_mps2": -2.0}]})
    backend = run_backend(sc)
    runner = make_runner(1, backend.forks_live)
    try:
        first = runner.reset(backend, 3)
        scenes, live = [first.result()], first.handle()
        scenes.extend(runner.advance(live, [KEEP] * 15).result())
        d = counterfactual_step(live, scenes, sc, load_planner(None, sc), "library", loop_predictors(sc), runner=runner)
    finally:
        runner.close()
        backend.close()
    w = d.window
    behind = np.flatnonzero((w.lane == w.lane[0]) & (w.history[:, -1, 0] < 0) & w.history_valid[:, -1])
    f = behind[np.argmax(w.history[behind, -1, 0])]  # the nearest follower (agent 0, the ego, is at x = 0)
    assert -30 < w.history[f, -1, 0] < -20 and d.true_valid[:, f, -1].all()
    keep, dec = d.plan_names.index("keep"), d.plan_names.index("decelerate")
    back = lambda xy: xy[keep, f, -1, 0] - xy[dec, f, -1, 0]  # noqa: E731  [m] further back under decelerate
    assert back(d.true) > 5.0
    assert back(d.predicted["epg_mgcn"]) > 0.5 * back(d.true)
    # and the forecast's reaction grows over the horizon, as the true one does
    mid = lambda xy: xy[keep, f, 12, 0] - xy[dec, f, 12, 0]  # noqa: E731  at 2.6 s
    assert 0 < mid(d.predicted["epg_mgcn"]) < back(d.predicted["epg_mgcn"]) and 0 < mid(d.true) < back(d.true)
    assert back(d.predicted["cv"]) == 0.0
