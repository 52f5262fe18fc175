"""Where along the road the 5 s error of the v3 test set lies (2026-12-17): per 100 m of the
agents' world x at the decision, the agents with a valid 5 s point, their share of the squared
5 s error and their RMSE@5s, for CV and the shipped default. It tests whether the RMSE tail
(`rmse_tail.txt`) is the braking into the bottleneck (which starts at x = 1,900 m):

    .venv/bin/python experiments/accuracy/rmse_tail_by_x.py > results/benchmarks/rmse_tail_by_x.txt
"""

import numpy as np
import torch

from epgsim.data.dataset import open_windows
from epgsim.data.windows import stack_windows
from epgsim.predict.evaluation import cv_predictor, torch_predictor
from epgsim.predict import checkpoint

torch.set_num_threads(2)
windows = open_windows("data/test_us101_v3")
model = checkpoint.load(checkpoint.resolve("default"))[0]
predictors = {"cv": cv_predictor(), "epg": torch_predictor(model)}
n_max = max(w.n_agents for w in windows)
err = {k: [] for k in predictors}
valid, world_x = [], []
with torch.inference_mode():
    for i in range(0, len(windows), 512):
        ws = windows[i:i + 512]
        b = stack_windows(ws, n_max=n_max)
        v = b["future_valid"] & b["agent_mask"][..., None]
        v[:, 0] = False  # the ego's future is the plan
        for k, p in predictors.items():
            err[k].append(p(b)[:, :, -1] - b["future"][:, :, -1])
        valid.append(v[:, :, -1])
        origin_x = np.array([w.origin[0] for w in ws])
        world_x.append(origin_x[:, None] + b["history"][:, :, -1, 0])  # local x is along the road
valid, world_x = np.concatenate(valid), np.concatenate(world_x)
for k in predictors:
    se = (np.concatenate(err[k]) ** 2).sum(-1)
    print(k, "RMSE5", np.sqrt(se[valid].mean()))
    for lo in range(0, 2500, 100):
        m = valid & (world_x >= lo) & (world_x < lo + 100)
        if m.sum():
            print(f"  x {lo:4d}-{lo + 100:4d}: n {m.sum():6d} share_se {se[m].sum() / se[valid].sum():.3f} "
                  f"rmse {np.sqrt(se[m].mean()):.2f}")
