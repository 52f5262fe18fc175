"""Safety judged state for state, as `regret_all_states` judges regret: at every recorded state
of an `epgsim seeds` directory (every group's decisions; a state any selector reached), the plan
each selector would choose there (from decisions.csv's scores: the highest, ties to the first
plan; `keep` always `keep`; the oracle on the true scores), and whether that plan's true branch
collides (at fault or not) or violates the 0.95 s TTC bound, and whether that was avoidable
(some plan of the state had neither). Lists the states where a choice collides.

    .venv/bin/python experiments/closed_loop/safety_all_states.py results/seeds_default > results/benchmarks/safety_all_states.txt
"""

import csv
import sys
from collections import Counter, defaultdict
from pathlib import Path

from epgsim.evaluate.scoring import best_plan

SELECTORS = ("epg_mgcn", "cv", "keep", "oracle")
TTC_BOUND_S = 0.95


def choice(sel: str, rows: list[dict]) -> str:
    if sel == "keep":
        return "keep"
    column = "true_score" if sel == "oracle" else f"{sel}_score"
    return best_plan({r["plan"]: float(r[column]) for r in rows})


def main(root: str) -> None:
    count: Counter = Counter()
    states = 0
    print(f"{root}: states where a selector's choice collides on its true branch")
    print("seed t_s group selector plan at_fault safe_plan_existed")
    for f in sorted(Path(root).glob("seed-*/decisions.csv")):
        groups = defaultdict(list)
        for r in csv.DictReader(f.open()):
            groups[(float(r["t_s"]), r["selectors"])].append(r)
        for (t, group), rows in sorted(groups.items()):
            states += 1
            by_plan = {r["plan"]: r for r in rows}
            safe = any(r["true_collision"] == "0" and float(r["true_min_ttc_s"]) >= TTC_BOUND_S for r in rows)
            for sel in SELECTORS:
                r = by_plan[choice(sel, rows)]
                collided, ttc = r["true_collision"] == "1", float(r["true_min_ttc_s"]) < TTC_BOUND_S
                count[sel, "collision"] += collided
                count[sel, "ttc_violation"] += ttc
                count[sel, "avoidable"] += (collided or ttc) and safe
                if collided:
                    print(f"{f.parent.name.split('-')[1]} {t:.1f} {group} {sel} {r['plan']} "
                          f"{r['true_at_fault_collision']} {int(safe)}")
    print(f"# {states} states: choices whose true branch collides / violates the TTC bound / either, avoidably")
    for sel in SELECTORS:
        print(f"# {sel}: {count[sel, 'collision']} / {count[sel, 'ttc_violation']} / {count[sel, 'avoidable']}")


if __name__ == "__main__":
    main(sys.argv[1])
