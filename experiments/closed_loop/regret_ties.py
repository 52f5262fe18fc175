"""Whether ties inflate the per-selector regret: of each selector's choices that differ from
the oracle's (over its own decisions, as `report.selector_outcomes` counts them), how many lose
true score, from a `epgsim seeds` directory's decisions.csv files.

    .venv/bin/python experiments/closed_loop/regret_ties.py results/seeds_default > results/benchmarks/regret_ties.txt
"""

import csv
import sys
from collections import Counter, defaultdict
from pathlib import Path

from epgsim.evaluate.scoring import best_plan


def main(root: str) -> None:
    decisions, differs, loses = Counter(), Counter(), Counter()
    for f in sorted(Path(root).glob("seed-*/decisions.csv")):
        groups = defaultdict(list)
        for r in csv.DictReader(f.open()):
            groups[(r["t_s"], r["selectors"])].append(r)
        for (_, sels), rows in groups.items():
            true = {r["plan"]: float(r["true_score"]) for r in rows}
            best = best_plan(true)
            for sel in sels.split("|"):
                if sel == "oracle":
                    continue
                mine = "keep" if sel == "keep" else best_plan({r["plan"]: float(r[f"{sel}_score"]) for r in rows})
                decisions[sel] += 1
                differs[sel] += mine != best
                loses[sel] += true[best] - true[mine] > 1e-9
    print(f"{root}: selector, decisions, choices differing from the oracle's, of those losing true score")
    for sel in decisions:
        print(f"{sel} {decisions[sel]} {differs[sel]} {loses[sel]}")


if __name__ == "__main__":
    main(sys.argv[1])
