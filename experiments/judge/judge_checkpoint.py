"""A candidate checkpoint judged by the plan-kind adoption rule (experiments/plan_kind/
adoption_rule.txt; experiments/branches5/adoption_rule.txt has the same conditions; where DIR holds
selectors_heldout.json, also the guided-lateral rule's condition (f) on the held-out seeds), from the files its
experiment's reproduce.sh writes into DIR: eval_synthetic.json and eval_ngsim.json (the
candidate as NAME beside the default as epg_mgcn) and seeds/ (`epgsim seeds` on 101-105 with the
candidate); the default's closed loop is results/seeds_default. Prints the rule it judges by
(experiments/X/adoption_rule.txt for DIR results/benchmarks/X), every condition, and
beside them (not judged) the other checkpoints of the experiment found in those files (DIR/
seeds_* closed loops, other models of the eval JSON) and the offline plan-effect error where
`epgsim eval` gave it. A fine-tune's training time includes its starting checkpoint's.

    .venv/bin/python experiments/judge/judge_checkpoint.py DIR NAME CKPT > DIR/outcome.txt
"""

import json
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[2] / "results"

SEEDS = (101, 102, 103, 104, 105)
OLD = "epg_mgcn"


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
    regret = load(root / "selectors.json")["selectors"]["epg_mgcn"]["regret"]
    ade = sum(load(root / f"seed-{s}" / "summary.json")["counterfactual"]["epg_mgcn"]["ade"] for s in SEEDS) / len(SEEDS)
    return {"share": err / true, "err": err, "true": true, "ttc": ttc, "collisions": coll,
            "regret": regret, "ade": ade}


def rule_of(d: Path) -> str:
    """The rule of the experiment whose outputs are in ``d``: results/benchmarks/X's is
    experiments/X/adoption_rule.txt (the rules are written by hand, so not under results/)."""
    try:
        rel = d.resolve().relative_to(RESULTS / "benchmarks")
    except ValueError:
        return f"the adoption rule of {d}"
    return f"experiments/{rel.as_posix()}/adoption_rule.txt"


def main(d: str, new: str, ckpt: str) -> None:
    from epgsim.predict.tables import record_wall_s, training_chain
    from epgsim.predict.checkpoint import load as load_checkpoint

    D, NEW = Path(d), new
    syn = load(D / "eval_synthetic.json")["models"]
    ngs = load(D / "eval_ngsim.json")["models"]
    new_cl, old_cl = closed_loop(D / "seeds"), closed_loop(RESULTS / "seeds_default")
    _, _, meta = load_checkpoint(ckpt)  # a fine-tune: its starting checkpoints' training counts too
    minutes = sum(record_wall_s(m) for m in training_chain(meta)) / 60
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
        ("e", "training loop [min] (with the checkpoints it was fine-tuned from)", minutes, 60.0, minutes <= 60.0, "at most 60"),
    ]
    held = D / "selectors_heldout.json"
    if held.is_file():  # since the guided-lateral rule: the selector targets on the held-out seeds 111-120
        h = load(held)["selectors"]
        e, c, k = h["epg_mgcn"], h["cv"], h["keep"]
        for key, what in (("collisions", "collisions"), ("ttc_violations", "TTC violations")):
            rows.append(("f", f"held-out 111-120: epg_mgcn {what} (against cv's; keep's {k[key]})", e[key], c[key],
                         e[key] <= min(c[key], k[key]), "not more than cv's and keep's"))
        rows.append(("f", f"held-out 111-120: epg_mgcn regret (against cv's; keep's {k['regret']:.4f})", e["regret"],
                     c["regret"], e["regret"] < min(c["regret"], k["regret"]), "lower than cv's and keep's"))
    print(f"{NEW} against {rule_of(D)} (written by experiments/judge/judge_checkpoint.py).")
    print(f"condition | quantity | {NEW} | default (or bound) | rule | holds")
    for cond, what, new, old, ok, rule in rows:
        print(f"({cond}) | {what} | {new:.4f} | {old:.4f} | {rule} | {'yes' if ok else 'NO'}")
    adopt = all(r[4] for r in rows)
    print(f"adopt: {'yes' if adopt else 'no'}")
    print(f"closed loop, new: plan-effect error behind {new_cl['err']:.3f} of {new_cl['true']:.3f} m (sum over seeds); "
          f"default: {old_cl['err']:.3f} of {old_cl['true']:.3f} m")
    print(f"closed loop, mean counterfactual ADE over the seeds: new {new_cl['ade']:.3f} m, default {old_cl['ade']:.3f} m; "
          f"epg_mgcn selector's regret: new {new_cl['regret']:.3f}, default {old_cl['regret']:.3f}")
    for other in sorted(D.glob("seeds_*")):  # other checkpoints of the experiment (not judged), e.g. a control
        o = closed_loop(other)
        print(f"closed loop, {other.name}: plan-effect error behind {o['err']:.3f} of {o['true']:.3f} m, share {o['share']:.4f}; "
              f"TTC violations + collisions {o['ttc'] + o['collisions']}; mean counterfactual ADE {o['ade']:.3f} m; "
              f"regret {o['regret']:.3f}")
    no_plan = load(RESULTS / "benchmarks" / "eval_synthetic_v3.json")["models"]["no_plan"]
    for name, m in [(NEW, syn[NEW])] + [(k, v) for k, v in syn.items() if k not in (NEW, OLD, "cv")] + [("default", syn[OLD])]:
        print(f"{name}: ADE / CV {m['ade'] / syn['cv']['ade']:.3f}, RMSE@5s / CV {m['rmse_s']['5'] / syn['cv']['rmse_s']['5']:.3f}; "
              f"below no-plan: planned windows {100 * (1 - m['planned']['ade'] / no_plan['planned']['ade']):.1f}%, "
              f"behind the ego {100 * (1 - m['planned_behind']['ade'] / no_plan['planned_behind']['ade']):.1f}%")


if __name__ == "__main__":
    main(*sys.argv[1:4])
    for name, m in load(Path(sys.argv[1]) / "eval_synthetic.json")["models"].items():
        if "plan_effect" in m:  # `epgsim eval`'s offline plan-effect error (recorded since 2026-12-17)
            pe = m["plan_effect"]
            print(f"offline plan-effect error / true effect on the test set's decisions, {name}: all {pe['all']['share']:.3f}, "
                  f"behind the ego {pe['behind']['share']:.3f} ({pe['behind']['error_m']:.3f} of {pe['behind']['true_m']:.3f} m)")
