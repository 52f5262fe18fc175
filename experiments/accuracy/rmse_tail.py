"""Where RMSE@5s comes from (2026-12-17): the tail of the 5 s errors on the v3 test set, for CV
and the shipped default, and the largest errors with their agents' motion. Prints a report:

    .venv/bin/python experiments/accuracy/rmse_tail.py > results/benchmarks/rmse_tail.txt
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
predictors = {"cv": cv_predictor(), "epg_mgcn": torch_predictor(model)}
n_max = max(w.n_agents for w in windows)
err = {k: [] for k in predictors}
valid, hist, fut = [], [], []
with torch.no_grad():
    for i in range(0, len(windows), 512):
        b = stack_windows(windows[i:i + 512], n_max=n_max)
        b["kind"] = np.array([1 if w.kind == "planned" else 0 for w in windows[i:i + 512]])
        v = b["future_valid"] & b["agent_mask"][..., None]
        v[:, 0] = False  # the ego's future is the plan
        for k, p in predictors.items():
            err[k].append(p(b)[:, :, -1] - b["future"][:, :, -1])
        valid.append(v[:, :, -1])
        hist.append(b["history"][:, :, -2:])
        fut.append(b["future"][:, :, -1])
valid = np.concatenate(valid)
hist, fut = np.concatenate(hist), np.concatenate(fut)
print(f"v3 test set, {len(windows)} windows, {valid.sum()} agents with a valid 5 s point")
for k in predictors:
    e = np.concatenate(err[k])
    d = np.hypot(e[..., 0], e[..., 1])[valid]
    se = np.sort(d ** 2)[::-1]
    share = np.cumsum(se) / se.sum()
    q = np.quantile(d, [0.5, 0.9, 0.99, 0.999])
    print(f"{k}: RMSE@5s {np.sqrt((d ** 2).mean()):.3f} m (along the road {np.sqrt((e[..., 0][valid] ** 2).mean()):.3f}, "
          f"across {np.sqrt((e[..., 1][valid] ** 2).mean()):.3f}); FDE@5s {d.mean():.3f}; quantiles 50/90/99/99.9%: "
          + " / ".join(f"{x:.2f}" for x in q)
          + f"; share of the squared error in the largest 1% / 5% / 10%: {share[d.size // 100]:.3f} / "
          f"{share[d.size // 20]:.3f} / {share[d.size // 10]:.3f}")
e = np.concatenate(err["epg_mgcn"])
d = np.where(valid, np.hypot(e[..., 0], e[..., 1]), 0.0)
print("the 10 largest epg_mgcn 5 s errors: error [m], speed at t0 [m/s], distance travelled in 5 s [m], position at t0 (local) [m]")
for j in np.argsort(d.ravel())[::-1][:10]:
    w, a = np.unravel_index(j, d.shape)
    speed = np.hypot(*(hist[w, a, -1] - hist[w, a, -2])) / 0.2
    print(f"  {d[w, a]:.1f}  {speed:.1f}  {np.hypot(*(fut[w, a] - hist[w, a, -1])):.1f}  ({hist[w, a, -1, 0]:.1f}, {hist[w, a, -1, 1]:.1f})")
