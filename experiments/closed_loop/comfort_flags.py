"""The `breaks_comfort` flags of the closed loop (2026-12-17): how many plans of
`results/run_default/decisions.csv` carry them, by plan, and why, at the first decision of seed
101 (5 s of `keep`): every flagged plan's comfort measures against nuPlan's bounds.

    .venv/bin/python experiments/closed_loop/comfort_flags.py > results/benchmarks/comfort_flags.txt
"""

import csv
from collections import Counter

import numpy as np

from epgsim.branching import make_runner
from epgsim.cli.loop_cmds import loop_predictors
from epgsim.evaluate.safety import COMFORT_BOUNDS, plan_comfort
from epgsim.closedloop import counterfactual_step, run_backend
from epgsim.scenario import load_scenario
from epgsim.sim import KEEP
from planners.base import load_planner


def main() -> None:
    rows = list(csv.DictReader(open("results/run_default/decisions.csv")))
    flagged = Counter(r["plan"] for r in rows if r["breaks_comfort"] == "1")
    plans = Counter(r["plan"] for r in rows)
    print(f"results/run_default/decisions.csv: {sum(flagged.values())} of {len(rows)} plans flagged breaks_comfort")
    for p in plans:
        print(f"  {p:<16} {flagged[p]:4d} of {plans[p]}")
    print("bounds:", COMFORT_BOUNDS)
    sc = load_scenario("scenarios/us101_onramp.yaml")
    backend, runner = run_backend(sc), make_runner(2, sc.backend)
    try:
        first = runner.reset(backend, 101)
        scenes, live = [first.result()], first.handle()
        scenes.extend(runner.advance(live, [KEEP] * 25).result())
        d = counterfactual_step(live, scenes, sc, load_planner(None, sc), "library", loop_predictors(sc), runner=runner)
    finally:
        runner.close()
        backend.close()
    print(f"seed 101, decision at {d.t_s:.1f} s: the flagged plans' comfort (`safety.comfort` of the plan's path)")
    for name, c, f in zip(d.plan_names, plan_comfort(d.plans_local, np.zeros(2), 0.2), d.plan_flags):
        if f.breaks_comfort:
            print(f"  {name:<16}", {k: round(v, 2) for k, v in c.items() if k != "comfortable"})


if __name__ == "__main__":
    main()
