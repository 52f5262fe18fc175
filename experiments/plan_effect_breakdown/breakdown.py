"""Where the closed loop's plan-effect error comes from: the decisions of `epgsim run` on the
default scenario (every group's, as summary.json's counterfactual block uses them), broken down
by plan, by the neighbour's place at the decision, by horizon and into the along-road and lateral
parts; with the gain of the predicted effect along the true one (sum dp.dt / sum dt.dt: 1 = the
true effect's size in its direction, 0 = none of it).

    .venv/bin/python experiments/plan_effect_breakdown/dump.py 101,102,103,104,105
    .venv/bin/python experiments/plan_effect_breakdown/breakdown.py data/analysis > results/benchmarks/plan_effect_breakdown/breakdown.txt

With ``NAME=CHECKPOINT`` arguments after the directory, those checkpoints predict the same
decisions again (the states are the run's; only the forecasts are new), beside the recorded
``epg_mgcn`` and ``cv``.
"""

import pickle
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def place(lane_rel: int, x: float) -> str:
    side = "behind" if x < 0 else "ahead"
    lane = {0: "same", -1: "left", 1: "right"}.get(lane_rel, "far")  # lanes count from the left
    return f"{side}/{lane}"


def repredict(d: dict, extra: dict) -> None:
    for name, predictor in extra.items():
        d["predicted"][name] = predictor.predict(
            {"history": d["history"], "history_valid": d["history_valid"], "category": d["category"]},
            d["plans_local"])


def main(root: str, checkpoints: list[str]) -> None:
    extra = {}
    if checkpoints:
        import torch

        from epgsim.predict import checkpoint as ck
        from epgsim.predict.base import TorchPredictor

        torch.set_num_threads(2)
        for arg in checkpoints:
            name, path = arg.split("=", 1)
            extra[name] = TorchPredictor(ck.load(ck.resolve(path))[0])
    predictors = ("epg_mgcn", "cv", *extra)
    rows = defaultdict(lambda: defaultdict(list))  # (predictor, key) -> lists
    for f in sorted(Path(root).glob("decisions_*.pkl")):
        for d in pickle.loads(f.read_bytes()):
            repredict(d, extra)
            names = list(d["plan_names"])
            kk = names.index("keep")
            v = d["true_valid"].copy()
            v[:, 0] = False
            x0 = d["history"][:, -1, 0]
            lane_rel = (d["lane"].astype(int) - int(d["lane"][0]))
            for name in predictors:
                pred = d["predicted"][name]
                for k, plan in enumerate(names):
                    if k == kk:
                        continue
                    both = v[k] & v[kk]
                    dp = pred[k] - pred[kk]
                    dt = d["true"][k] - d["true"][kk]
                    for j in np.flatnonzero(both.any(-1)):
                        m = both[j]
                        keys = ["all", f"plan {plan}", f"place {place(lane_rel[j], x0[j])}"]
                        if x0[j] < 0:
                            keys += ["behind", f"behind plan {plan}", f"{place(lane_rel[j], x0[j])} {plan}"]
                            target = -1 if plan.endswith("left") else 1 if plan.endswith("right") else None
                            keys.append("behind target_lane" if lane_rel[j] == target else "behind other")
                        for key in keys:
                            r = rows[(name, key)]
                            r["dp"].append(dp[j][m]); r["dt"].append(dt[j][m]); r["t"].append(np.flatnonzero(m))
    print(f"{root}: plan-effect error |dp - dt| against the true effect |dt| (means over neighbour-steps, m)")
    print("predictor key points err true share pred_size gain err_along err_lateral true_along true_lateral")
    for (name, key), r in sorted(rows.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        dp, dt = np.concatenate(r["dp"]), np.concatenate(r["dt"])
        err = np.linalg.norm(dp - dt, axis=-1)
        true = np.linalg.norm(dt, axis=-1)
        gain = float((dp * dt).sum() / max((dt * dt).sum(), 1e-12))
        print(f"{name} {key.replace(' ', '_')} {len(err)} {err.mean():.3f} {true.mean():.3f} {err.mean() / max(true.mean(), 1e-12):.3f} "
              f"{np.linalg.norm(dp, axis=-1).mean():.3f} {gain:.3f} {np.abs(dp - dt)[:, 0].mean():.3f} "
              f"{np.abs(dp - dt)[:, 1].mean():.3f} {np.abs(dt)[:, 0].mean():.3f} {np.abs(dt)[:, 1].mean():.3f}")
    for name in predictors:
        part = {key: float(np.linalg.norm(np.concatenate(rows[(name, key)]["dp"]) - np.concatenate(rows[(name, key)]["dt"]),
                                          axis=-1).sum()) for key in ("behind", "behind target_lane")}
        print(f"# {name}: share of the summed plan-effect error behind the ego that is the target lane's followers "
              f"(behind the ego in the lane a lane-changing plan goes to): {part['behind target_lane'] / part['behind']:.3f}")
    print("# behind the ego, by horizon step (epg_mgcn): step err true share gain")
    r = rows[("epg_mgcn", "behind")]
    dp, dt, t = np.concatenate(r["dp"]), np.concatenate(r["dt"]), np.concatenate(r["t"])
    for s in range(0, 25, 4):
        m = t == s
        e = np.linalg.norm(dp[m] - dt[m], axis=-1).mean(); tr = np.linalg.norm(dt[m], axis=-1).mean()
        g = (dp[m] * dt[m]).sum() / max((dt[m] * dt[m]).sum(), 1e-12)
        print(f"step {s + 1} {e:.3f} {tr:.3f} {e / max(tr, 1e-12):.3f} {g:.3f}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
