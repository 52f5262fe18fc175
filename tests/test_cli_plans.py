"""`epgsim compare --plans` with plans written on the command line (`name=kind:accel[:lc]`),
validated as a scenario's plans are; and the predictor warning (`report.predictor_warnings`)."""

import json
import math

import pytest
import yaml

from epgsim.cli import cli
from epgsim.cli.loop_cmds import _plans_option
from epgsim.closedloop import report as R
from epgsim.errors import UserError
from epgsim.scenario import parse_scenario

BASE = {"name": "t", "backend": "highway_env", "plans": [{"name": "keep", "kind": "keep"},
                                                          {"name": "decelerate", "kind": "decelerate"}]}


def _plans(*values):
    return [(p.name, p.kind, p.accel_mps2, p.lane_change_s) for p in _plans_option(values, parse_scenario(BASE)).plans]


def test_written_plans_names_and_repeats(capsys):
    assert _plans("keep=keep,soft=accelerate:0.8,hard=accelerate:2.0") == [
        ("keep", "keep", None, 3.0), ("soft", "accelerate", 0.8, 3.0), ("hard", "accelerate", 2.0, 3.0)]
    # repeated, mixed with the scenario's names, a lane change's duration; keep added first with a note
    assert _plans("decelerate", "l=decelerate_left:-1.0:2.5") == [
        ("keep", "keep", None, 3.0), ("decelerate", "decelerate", None, 3.0), ("l", "decelerate_left", -1.0, 2.5)]
    assert "added 'keep'" in capsys.readouterr().err
    assert _plans() == [("keep", "keep", None, 3.0), ("decelerate", "decelerate", None, 3.0)]  # not given: all


@pytest.mark.parametrize("value, message", [
    ("soft=accelerate:-0.8", "--plans 'soft=accelerate:-0.8': accel_mps2: -0.8 m/s^2 contradicts kind 'accelerate': must be positive"),
    ("k=keep:0.5", "--plans 'k=keep:0.5': accel_mps2: 0.5 m/s^2 contradicts kind 'keep'"),
    ("x=accelerate:9", "--plans 'x=accelerate:9': accel_mps2: must be in [-6, 4]"),
    ("x=change_left:0:0.5", "--plans 'x=change_left:0:0.5': lane_change_s: must be in [1, 8]"),
    ("x=fly:1", "--plans 'x=fly:1': kind: must be one of"),
    ("x=accelerate:fast", "--plans 'x=accelerate:fast': accel_mps2: must be a number, got 'fast'"),
    ("x=accelerate:nan", "must be a number"),
    ("x=accelerate:1:3:4", "write a plan as name=kind[:accel_mps2[:lane_change_s]]"),
    ("=keep", "write a plan as"),
    ("a=accelerate:1,a=accelerate:2", "--plans: duplicate plan names a"),
    ("keep,fly", "--plans: unknown plan(s) fly"),
])
def test_bad_written_plans(value, message):
    with pytest.raises(UserError) as e:
        _plans(value)
    assert message in str(e.value)


def _main(args, capsys) -> tuple[int, str, str]:
    from epgsim.cli import main

    with pytest.raises(SystemExit) as e:
        main(args)
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


def test_bad_spec_through_the_command_line(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(BASE))
    code, _, err = _main(["compare", str(f), "--at", "4", "--plans", "keep=keep,hard=accelerate:-2"], capsys)
    assert code == 2 and "Traceback" not in err
    assert err == "error: --plans 'hard=accelerate:-2': accel_mps2: -2 m/s^2 contradicts kind 'accelerate': must be positive\n"
    assert "compare" in cli.commands


def test_written_plans_through_compare(tmp_path, capsys):
    """highway-env: keep, and two accelerations the what-if tells apart."""
    import csv

    sc = {**BASE, "seed": 3, "duration_s": 10, "traffic": {"warmup_s": 5, "preset": "free"},
          "road": {"lanes": 3, "length_m": 1000, "speed_limit_mps": 30.0}, "ego": {"lane": 1, "speed_mps": 22.0}}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(sc))
    code, out, err = _main(["compare", str(f), "--at", "3", "--plans", "soft=accelerate:0.8",
                            "--plans", "hard=accelerate:2.0", "--out", str(tmp_path / "cmp")], capsys)
    assert code == 0, err
    assert "added 'keep'" in err
    rows = list(csv.DictReader((tmp_path / "cmp" / "plans.csv").open()))
    progress = {row["plan"]: float(row["progress_m"]) for row in rows}
    assert list(progress) == ["keep", "soft", "hard"]
    assert progress["hard"] > progress["soft"] + 1.0 > progress["keep"] + 2.0


# -- the honest warning: a predictor worse than constant velocity -------------------------------

def test_predictor_warnings_from_recorded_numbers():
    cf = {"epg_mgcn": {"ade": 3.0}, "cv": {"ade": 2.0}, "alt": {"ade": 1.5}, "empty": {"ade": float("nan")}}
    (w,) = R.predictor_warnings(cf)
    assert {k: w[k] for k in ("kind", "predictor", "ade_m", "cv_ade_m", "ratio")} == {
        "kind": "ade_worse_than_cv", "predictor": "epg_mgcn", "ade_m": 3.0, "cv_ade_m": 2.0, "ratio": 1.5}
    assert "epgsim generate" in w["advice"] and "epgsim train" in w["advice"] and "predictor.checkpoint" in w["advice"]
    assert R.predictor_warnings({"epg_mgcn": {"ade": 1.0}, "cv": {"ade": 2.0}}) == []
    assert R.predictor_warnings({"epg_mgcn": {"ade": 2.0}, "cv": {"ade": 2.0}}) == []  # equal: not worse
    assert R.predictor_warnings({"epg_mgcn": {"ade": 3.0}}) == []  # no constant velocity to compare with
    assert R.predictor_warnings({"epg_mgcn": {"ade": 3.0}, "cv": {"ade": math.nan}}) == []
    (x,) = R.predictor_warnings({"cv": {"ade": 1.0}, "mine": {"ade": 1.2}})
    assert x["predictor"] == "mine" and "--predictor mine" in x["advice"] and x["ratio"] == pytest.approx(1.2)
    (line,) = R.warning_lines([w])
    assert line.startswith("warning: epg_mgcn's counterfactual ADE 3.00 m is worse than constant velocity's 2.00 m (x1.50)")
    json.dumps(w)  # JSON-ready


def test_aggregate_summaries_warn_on_mean_ade():
    def run(seed, ade):
        sel = {"collisions": 0, "ttc_violations": 0, "ttc_violations_avoidable": 0, "decisions": 1, "regret": 0.0,
               "regret_score": 0.0, "progress_m": 1.0, "min_gap_m": 1.0}
        cf = {p: {"ade": a, "fde": a, "plan_effect_error": 1.0, "true_plan_effect": 1.0, "plan_effect_error_behind": 1.0,
                  "true_plan_effect_behind": 1.0} for p, a in ade.items()}
        return {"seed": seed, "selectors": {"keep": sel}, "counterfactual": cf}

    agg = R.aggregate_summaries([run(1, {"epg_mgcn": 3.0, "cv": 2.0}), run(2, {"epg_mgcn": 1.0, "cv": 2.0})])
    assert agg["warnings"] == []  # mean 2.0 against 2.0
    agg = R.aggregate_summaries([run(1, {"epg_mgcn": 3.0, "cv": 2.0}), run(2, {"epg_mgcn": 2.0, "cv": 2.0})])
    assert [(w["predictor"], w["ratio"]) for w in agg["warnings"]] == [("epg_mgcn", 1.25)]
