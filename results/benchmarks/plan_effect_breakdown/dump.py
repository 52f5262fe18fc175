"""Run the closed loop of the default scenario on given seeds and pickle the decisions."""
import pickle, sys, time
from pathlib import Path
from epgsim.scenario import load_scenario
from epgsim.cli import _predictor_loader
from epgsim.loop import SELECTORS, closed_loop
from planners.base import load_planner

OUT = sys.argv[2] if len(sys.argv) > 2 else "data/analysis"

def main():
    sc = load_scenario("scenarios/us101_onramp.yaml")
    for seed in map(int, sys.argv[1].split(",")):
        t = time.time()
        res = closed_loop(sc, seed, load_planner(sc.planner, sc), sc.planner or "library", _predictor_loader(sc), SELECTORS, workers=2)
        slim = [dict(t_s=d.t_s, selectors=d.selectors, plan_names=d.plan_names, true=d.true, true_valid=d.true_valid,
                     predicted=d.predicted, history=d.window.history, history_valid=d.window.history_valid,
                     lane=d.window.lane, category=d.window.category, plans_local=d.plans_local, ids=d.window.ids)
                for d in res.decisions]
        Path(f"{OUT}/decisions_{seed}.pkl").write_bytes(pickle.dumps(slim))
        print(seed, len(slim), f"{time.time()-t:.0f} s", flush=True)

if __name__ == '__main__':
    main()
