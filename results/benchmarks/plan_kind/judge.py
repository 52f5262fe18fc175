"""The plan-kind experiment judged by its pre-registered rule (adoption_rule.txt beside this
file), from the files reproduce.sh writes; prints every condition with its numbers.

    .venv/bin/python results/benchmarks/plan_kind/judge.py > results/benchmarks/plan_kind/outcome.txt
"""

import json
from pathlib import Path

D = Path(__file__).parent
SEEDS = (101, 102, 103, 104, 105)
NEW, OLD = "epg_mgcn_plan_kind", "epg_mgcn"


def load(p):
    return json.loads(Path(p).read_text())


def closed_loop(root: Path) -> dict:
    err = true = 0.0
    ttc = coll = 0
    for s in SEEDS:
        d = load(root / f"seed-{s}" / "summary.json")
        cf = d["counterfactual"]["epg_mgcn"]
        err += cf["plan_effect_error_behind"]
        true += cf["true_plan_effect_behind"]
        ttc += d["selectors"]["epg_mgcn"]["ttc_violations"]
        coll += d["selectors"]["epg_mgcn"]["collisions"]
    return {"share": err / true, "err": err, "true": true, "ttc": ttc, "collisions": coll}


def main() -> None:
    from epgsim.evaluate.accuracy import training_wall_s
    from epgsim.predict.checkpoint import load as load_checkpoint

    syn = load(D / "eval_synthetic.json")["models"]
    ngs = load(D / "eval_ngsim.json")["models"]
    new_cl, old_cl = closed_loop(D / "seeds"), closed_loop(D.parent.parent / "seeds_default")
    _, _, meta = load_checkpoint("data/models/epg_mgcn_plan_kind.pt")
    minutes = training_wall_s(meta["history"]) / 60
    rows = [
        ("a", "ADE planned, behind the ego [m]", syn[NEW]["planned_behind"]["ade"], syn[OLD]["planned_behind"]["ade"],
         syn[NEW]["planned_behind"]["ade"] < syn[OLD]["planned_behind"]["ade"], "lower than the default's"),
        ("b", "ADE, v3 test set [m]", syn[NEW]["ade"], syn[OLD]["ade"],
         syn[NEW]["ade"] <= 1.01 * syn[OLD]["ade"], "at most 1.01 x the default's"),
        ("c", "zero-shot ADE, US-101 test half [m]", ngs[NEW]["ade"], ngs[OLD]["ade"],
         ngs[NEW]["ade"] <= 1.02 * ngs[OLD]["ade"], "at most 1.02 x the default's"),
        ("c", "zero-shot RMSE@5s, US-101 test half [m]", ngs[NEW]["rmse_s"]["5"], ngs["cv"]["rmse_s"]["5"],
         ngs[NEW]["rmse_s"]["5"] < ngs["cv"]["rmse_s"]["5"], "below CV's (the second number)"),
        ("d", "plan-effect error behind / true effect, seeds 101-105", new_cl["share"], old_cl["share"],
         new_cl["share"] < old_cl["share"], "lower than the default's"),
        ("d", "epg_mgcn TTC violations + collisions, seeds 101-105", new_cl["ttc"] + new_cl["collisions"],
         old_cl["ttc"] + old_cl["collisions"], new_cl["ttc"] + new_cl["collisions"] <= old_cl["ttc"] + old_cl["collisions"],
         "not more than the default's"),
        ("e", "training loop [min]", minutes, 60.0, minutes <= 60.0, "at most 60"),
    ]
    print("The plan-kind experiment against adoption_rule.txt (written by judge.py).")
    print("condition | quantity | epg_mgcn_plan_kind | default (or bound) | rule | holds")
    for cond, what, new, old, ok, rule in rows:
        print(f"({cond}) | {what} | {new:.4f} | {old:.4f} | {rule} | {'yes' if ok else 'NO'}")
    adopt = all(r[4] for r in rows)
    print(f"adopt: {'yes' if adopt else 'no'}")
    print(f"closed loop, new: plan-effect error behind {new_cl['err']:.3f} of {new_cl['true']:.3f} m (sum over seeds); "
          f"default: {old_cl['err']:.3f} of {old_cl['true']:.3f} m")


if __name__ == "__main__":
    main()
