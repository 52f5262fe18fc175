"""The seed-103 diagnosis quoted in README ("The closed loop on the default scenario"): the
default scenario's closed loop with the epg_mgcn selector alone and the braking-leader check
OFF (as before its adoption on 2026-12-14), seed 103, then
 - at 51 s, the leader in the ego's lane under `keep`: its speed now and at +5 s, forecast by
   each predictor and true;
 - over every decision, every plan against `keep`, the neighbours behind the ego, every future
   step: the predicted and true plan effects (displacement between the plan's and keep's
   futures), their correlation along the road, the error as a share of the true effect, and
   the same after the best uniform scale of the predicted effect.
Writes results/benchmarks/braking_check/diagnose_seed103.json. Run from the repository root:
    .venv/bin/python experiments/braking_check/diagnose_seed103.py
"""
import json
from pathlib import Path

import numpy as np

from epgsim.cli.loop_cmds import loop_predictors
from epgsim.closedloop import closed_loop
from epgsim.scenario import load_scenario
from epgsim.sim import STEP_S
from planners.base import load_planner

OUT = Path(__file__).resolve().parents[2] / "results" / "benchmarks" / "braking_check" / "diagnose_seed103.json"

if __name__ == "__main__":
    sc = load_scenario(Path(__file__).with_name("us101_onramp_no_braking.yaml"))
    res = closed_loop(sc, 103, load_planner(sc.planner, sc), "library", lambda: loop_predictors(sc), ("epg_mgcn",),
                      workers=2)
    out: dict = {"seed": 103, "braking_check": False, "decisions": len(res.decisions)}
    d = next(d for d in res.decisions if abs(d.t_s - 51.0) < 1e-6)
    w, k = d.window, d.plan_names.index("keep")
    ahead = [i for i in range(1, w.n_agents) if w.history_valid[i, -1] and w.lane[i] == w.lane[0] and w.history[i, -1, 0] > 0]
    lead = min(ahead, key=lambda i: w.history[i, -1, 0])
    speed_5s = lambda xy: float((xy[-1, 0] - xy[-2, 0]) / STEP_S)  # noqa: E731
    out["leader_at_51s_mps"] = {"now": float((w.history[lead, -1, 0] - w.history[lead, -2, 0]) / STEP_S),
                                **{f"{p}_at_5s": speed_5s(d.predicted[p][k, lead]) for p in d.predicted},
                                "true_at_5s": speed_5s(d.true[k, lead])}
    pred, true = [], []
    for d in res.decisions:
        v = d.true_valid.copy()
        v[:, 0] = False
        kk = d.plan_names.index("keep")
        behind = d.window.history[:, -1, 0] < 0
        for j in range(len(d.plan_names)):
            if j != kk:
                m = v[j] & v[kk] & behind[:, None]
                pred.append((d.predicted["epg_mgcn"][j] - d.predicted["epg_mgcn"][kk])[m])
                true.append((d.true[j] - d.true[kk])[m])
    p, t = np.concatenate(pred), np.concatenate(true)
    size = float(np.linalg.norm(t, axis=-1).mean())
    scale = float((p * t).sum() / (p * p).sum())
    out["plan_effect_behind"] = {
        "points": len(p), "predicted_mean_m": float(np.linalg.norm(p, axis=-1).mean()), "true_mean_m": size,
        "corr_along_road": float(np.corrcoef(p[:, 0], t[:, 0])[0, 1]),
        "error_share_of_true": float(np.linalg.norm(p - t, axis=-1).mean()) / size,
        "best_scale": scale, "error_share_after_best_scale": float(np.linalg.norm(scale * p - t, axis=-1).mean()) / size}
    OUT.write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")
    print(json.dumps(out, indent=2, sort_keys=True))
