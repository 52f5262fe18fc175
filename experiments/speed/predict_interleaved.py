"""Prediction latency of two versions of epgsim's code, interleaved call by call.

This host's speed drifts by tens of percent within minutes, so two `epgsim bench predict` runs
taken one after the other do not compare. Here one worker process per version (a git worktree
of OLD, and the working tree) loads the same checkpoint and synthetic scene
(`epgsim.predict.bench.synthetic_scene`) and calls the model as its version's
`TorchPredictor` does (under ``no_grad`` or ``inference_mode``); the parent asks them for one timed call at a time,
alternating the versions (and the K values) call by call, so that both see the same host.
Only one worker computes at a time. Output: medians per version, and the median of the
per-round ratios new / old.

    .venv/bin/python experiments/speed/predict_interleaved.py OLD_COMMIT [--calls 400] [--categories mostly_cars] [--json OUT]
    .venv/bin/python experiments/speed/predict_interleaved.py OLD_COMMIT --train DATA [--batch 128] --calls 80 --warmup 4
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

WORKER = r"""
import sys, time, torch
torch.set_num_threads(int(sys.argv[2]))
from epgsim.predict import checkpoint as ck
from epgsim.predict.bench import synthetic_scene
model, _, _ = ck.load(ck.resolve(sys.argv[1])); model.eval()
# the model called as this version's own predictor calls it (no_grad before commit 416c1fe)
import inspect
from epgsim.predict.base import TorchPredictor
grad_mode = torch.inference_mode if "inference_mode" in inspect.getsource(TorchPredictor.predict) else torch.no_grad
scenes = {}
for line in sys.stdin:
    n, k = map(int, line.split())
    if n not in scenes:
        scenes[n] = synthetic_scene(n, 10)
        if sys.argv[3] == "mostly_cars":  # about 10% trucks and 3% motorcycles, like the scenarios
            cat = torch.zeros_like(scenes[n][2])
            cat[0, n - max(1, n // 10) - max(1, n // 30):] = 1
            cat[0, n - max(1, n // 30):] = 2
            scenes[n] = scenes[n][:2] + (cat,) + scenes[n][3:]
    h, hv, cat, am, plans = scenes[n]
    with grad_mode():
        t0 = time.perf_counter(); model(h, hv, cat, am, plans[:, :k]); dt = time.perf_counter() - t0
    print(1e3 * dt, flush=True)
"""

#: ``--train DATA``: one optimiser step (forward, backward, Adam) on a batch of DATA's windows
TRAIN_WORKER = r"""
import itertools, sys, time, torch
torch.set_num_threads(int(sys.argv[2]))
from epgsim.data.dataset import collate_windows, open_windows
from epgsim.predict import checkpoint as ck
from epgsim.predict.train import batch_loss
torch.use_deterministic_algorithms(True)  # as `epgsim train` runs
model, _, _ = ck.load(ck.resolve(sys.argv[1])); model.train()
opt = torch.optim.Adam(model.parameters(), lr=1e-6)
windows = open_windows(sys.argv[3], verify=False)[:int(sys.argv[4]) * 8]
batches = itertools.cycle([{k: torch.as_tensor(v) for k, v in collate_windows(windows[i:i + int(sys.argv[4])]).items()}
                           for i in range(0, len(windows), int(sys.argv[4]))])
for line in sys.stdin:
    b = next(batches)
    t0 = time.perf_counter()
    opt.zero_grad()
    batch_loss(model, b).backward()
    opt.step()
    print(1e3 * (time.perf_counter() - t0), flush=True)
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("old")
    ap.add_argument("--checkpoint", default=None, help="default: the working tree's shipped default")
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--agents", type=int, default=30)
    ap.add_argument("--ks", default="1,5")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--categories", choices=("uniform", "mostly_cars"), default="uniform",
                    help="uniform: `synthetic_scene`'s (`epgsim bench predict`); mostly_cars: the rest cars")
    ap.add_argument("--train", metavar="DATA", default=None,
                    help="time training steps instead: batches of --batch windows of DATA (8 of them, in turn)")
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    root = Path(__file__).resolve().parents[2]
    ckpt = str(Path(a.checkpoint).resolve()) if a.checkpoint else str(root / "epgsim/checkpoints/default.pt")
    ks = [0] if a.train else [int(k) for k in a.ks.split(",")]  # K 0: a training step
    wt = tempfile.mkdtemp(prefix="epgsim-pil-")
    subprocess.run(["git", "-C", str(root), "worktree", "add", "-f", wt, a.old], check=True, capture_output=True)
    workers: dict[str, subprocess.Popen] = {}
    try:
        for name, src in (("old", wt), ("new", str(root))):
            # OpenMP's default wait policy, as `epgsim bench predict` and the predictor run: a
            # worker's threads spin a little after each call, which can slow the other worker's
            # next call, so the absolute ms are not `bench predict`'s; the ratios are the result
            # (OMP_WAIT_POLICY=PASSIVE, tried, puts a thread wake-up before each of a call's
            # ~900 ops instead: not how the predictor runs)
            env = dict(os.environ, PYTHONPATH=src)
            argv = ([TRAIN_WORKER, ckpt, str(a.threads), str(Path(a.train).resolve()), str(a.batch)] if a.train
                    else [WORKER, ckpt, str(a.threads), a.categories])
            workers[name] = subprocess.Popen([sys.executable, "-c", *argv], cwd=src, env=env,
                                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

        def call(name: str, k: int) -> float:
            w = workers[name]
            w.stdin.write(f"{a.agents} {k}\n")
            w.stdin.flush()
            return float(w.stdout.readline())

        times = {(v, k): [] for v in workers for k in ks}
        for i in range(a.warmup + a.calls):
            order = ("old", "new") if i % 2 == 0 else ("new", "old")
            for k in ks:
                for v in order:
                    ms = call(v, k)
                    if i >= a.warmup:
                        times[v, k].append(ms)
        for w in workers.values():
            w.stdin.close()
            w.wait()
    finally:
        for w in workers.values():
            if w.poll() is None:
                w.kill()
        subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", wt], capture_output=True)
    what = (f"ms per training step (batch {a.batch} of {a.train}), K '0'" if a.train else "ms per EPG-MGCN call")
    out = {"what": what + ", two code versions interleaved call by call on one host",
           "old": a.old, "new": "working tree", "checkpoint": ckpt, "calls": a.calls, "warmup": a.warmup,
           "threads": a.threads,
           **({"train_data": a.train, "batch": a.batch} if a.train
              else {"agents": a.agents, "categories": a.categories, "ks": ks}),
           "median_ms": {}, "median_round_ratio_new_over_old": {}}
    for k in ks:
        for v in ("old", "new"):
            out["median_ms"].setdefault(v, {})[str(k)] = round(statistics.median(times[v, k]), 3)
        out["median_round_ratio_new_over_old"][str(k)] = round(statistics.median(
            n / o for o, n in zip(times["old", k], times["new", k])), 3)
    print(json.dumps(out, indent=1))
    if a.json:
        from epgsim.atomic import write_json  # the installed (editable) package

        write_json(a.json, out)


if __name__ == "__main__":
    main()
