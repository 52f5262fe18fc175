"""The closed loop of the default scenario (`epgsim run`'s: every selector, the shipped checkpoint)
on the given seeds, each seed's decisions pickled as DIR/decisions_<seed>.pkl (what `breakdown.py`
reads: the window, the plans, the true and the predicted futures of every decision).

    .venv/bin/python experiments/plan_effect_breakdown/dump.py 101,102,103,104,105 data/analysis
    .venv/bin/python experiments/plan_effect_breakdown/dump.py 121,122,123 data/analysis_tune
"""

import pickle
import sys
import time
from pathlib import Path

from epgsim.cli.loop_cmds import loop_predictor_loader
from epgsim.closedloop import SELECTORS, closed_loop
from epgsim.scenario import load_scenario
from planners.base import load_planner


def main(seeds: str, out: str) -> None:
    sc = load_scenario("scenarios/us101_onramp.yaml")
    Path(out).mkdir(parents=True, exist_ok=True)
    for seed in map(int, seeds.split(",")):
        t = time.time()
        res = closed_loop(sc, seed, load_planner(sc.planner, sc), sc.planner or "library", loop_predictor_loader(sc),
                          SELECTORS, workers=2)
        slim = [dict(t_s=d.t_s, selectors=d.selectors, plan_names=d.plan_names, true=d.true, true_valid=d.true_valid,
                     predicted=d.predicted, history=d.window.history, history_valid=d.window.history_valid,
                     lane=d.window.lane, category=d.window.category, plans_local=d.plans_local, ids=d.window.ids)
                for d in res.decisions]
        (Path(out) / f"decisions_{seed}.pkl").write_bytes(pickle.dumps(slim))
        print(seed, len(slim), f"{time.time() - t:.0f} s", flush=True)


if __name__ == "__main__":  # the closed loop spawns its simulation's root process
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "data/analysis")
