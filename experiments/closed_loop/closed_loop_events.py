"""The safety events of an `epgsim seeds` directory, from its decisions.csv and summary.json files:
every chosen plan whose true branch violates the 0.95 s TTC bound or collides (seed, time,
selector, plan, the selector's predicted score, true score and minimum TTC, whether some plan of
the same decision was safe on its true branch), and per seed the counterfactual ADE and the
plan-effect error behind the ego over the true effect.

    .venv/bin/python experiments/closed_loop/closed_loop_events.py results/seeds_default > results/benchmarks/closed_loop_events.txt
"""

import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

TTC_BOUND_S = 0.95


def unsafe(r: dict) -> bool:
    return float(r["true_min_ttc_s"]) < TTC_BOUND_S or r["true_collision"] == "1"


def main(root: str) -> None:
    print(f"{root}: chosen plans whose true branch violates the TTC bound or collides")
    print("seed t_s selector plan predicted_score true_score true_min_ttc_s true_collision at_fault safe_plan_existed")
    effect = defaultdict(lambda: [0.0, 0.0])
    for d in sorted(Path(root).glob("seed-*")):
        seed = d.name.split("-")[1]
        groups = defaultdict(list)
        for r in csv.DictReader((d / "decisions.csv").open()):
            groups[(float(r["t_s"]), r["selectors"])].append(r)
        for (t, _), rows in sorted(groups.items()):
            safe_exists = any(not unsafe(r) for r in rows)
            for r in rows:
                for sel in filter(None, r["chosen_by"].split("|")):
                    if unsafe(r):
                        pred = r.get(f"{sel}_score", "")
                        print(f"{seed} {t:.1f} {sel} {r['plan']} {pred or '-'} {r['true_score']} {r['true_min_ttc_s']} "
                              f"{r['true_collision']} {r['true_at_fault_collision']} {int(safe_exists)}")
        s = json.loads((d / "summary.json").read_text())
        for name, c in s["counterfactual"].items():
            effect[name][0] += c["plan_effect_error_behind"]
            effect[name][1] += c["true_plan_effect_behind"]
            print(f"# seed {seed} {name}: counterfactual ADE {c['ade']:.2f} m, FDE {c['fde']:.2f} m, plan-effect error "
                  f"behind {c['plan_effect_error_behind']:.3f} of {c['true_plan_effect_behind']:.3f} m "
                  f"({c['plan_effect_error_behind'] / c['true_plan_effect_behind']:.3f}); all neighbours "
                  f"{c['plan_effect_error']:.3f} of {c['true_plan_effect']:.3f} m")
    for name, (err, true) in effect.items():
        print(f"# summed over the seeds, {name}: plan-effect error behind {err:.3f} of {true:.3f} m ({err / true:.3f})")


if __name__ == "__main__":
    main(sys.argv[1])
