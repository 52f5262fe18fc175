"""The plan-kind experiment's diagnosis (adoption_rule.txt beside this file): one checkpoint on
the v3 test set, each window's ego future read three ways -- with the window's own kind (what
`epgsim eval` does), all as counterfactual plans (1), all as recorded futures (0) -- and the ADE
over natural windows, planned windows and the planned windows' neighbours behind the ego.

If the recorded ego futures of natural windows carry information about the neighbours that a
counterfactual plan does not (the ego brakes because its leader does), the natural windows come
out worse read as counterfactual than read as recorded, and the planned ones better.

    .venv/bin/python experiments/plan_kind/read_as.py CKPT DATA OUT.json
"""

import json
import sys

import numpy as np


def main(ckpt: str, data: str, out: str) -> None:
    import torch

    from epgsim.data.dataset import open_windows
    from epgsim.predict.evaluation import evaluate
    from epgsim.predict import checkpoint
    from epgsim.predict.base import TorchPredictor

    torch.set_num_threads(2)
    model, _, _ = checkpoint.load(ckpt)
    p = TorchPredictor(model)
    windows = open_windows(data)
    natural = [w for w in windows if w.kind == "natural"]

    def read_as(kind):
        if kind is None:
            return lambda b: p.predict_batch(b, b["ego_plan"][:, None], b["kind"])[:, 0]
        return lambda b: p.predict_batch(b, b["ego_plan"][:, None], np.full(len(b["kind"]), kind))[:, 0]

    ways = {"own_kind": read_as(None), "all_counterfactual": read_as(1), "all_recorded": read_as(0)}
    res = {"checkpoint": ckpt, "data": data, "windows": len(windows), "natural_windows": len(natural),
           "reads_plan_kind": bool(getattr(model.config, "use_plan_kind", False)), "ade_m": {}}
    on_all = evaluate(ways, windows)["models"]
    on_natural = evaluate(ways, natural)["models"]
    for name in ways:
        res["ade_m"][name] = {"all": on_all[name]["ade"], "natural": on_natural[name]["ade"],
                              "planned": on_all[name]["planned"]["ade"],
                              "planned_behind": on_all[name]["planned_behind"]["ade"]}
    with open(out, "w") as f:
        json.dump(res, f, indent=2, sort_keys=True)
        f.write("\n")
    for name, r in res["ade_m"].items():
        print(f"{name:<20}" + "  ".join(f"{k} {v:.3f}" for k, v in r.items()))


if __name__ == "__main__":
    main(*sys.argv[1:4])
