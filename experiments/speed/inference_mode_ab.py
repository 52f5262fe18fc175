"""The shipped default's call (N=30, K=5, `epgsim.predict.bench.synthetic_scene`) under
``torch.no_grad`` and under ``torch.inference_mode``, interleaved call by call in one process.

    .venv/bin/python experiments/speed/inference_mode_ab.py [--calls 400] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import torch

from epgsim.atomic import write_json
from epgsim.predict import checkpoint as ck
from epgsim.predict.bench import synthetic_scene


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=400)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    torch.set_num_threads(2)
    model, _, _ = ck.load(ck.resolve("default"))
    model.eval()
    h, hv, cat, am, plans = synthetic_scene(30, 5)
    modes = {"no_grad": torch.no_grad, "inference_mode": torch.inference_mode}
    times: dict[str, list[float]] = {m: [] for m in modes}
    for i in range(a.warmup + a.calls):
        for name in (list(modes) if i % 2 == 0 else list(modes)[::-1]):
            with modes[name]():
                t0 = time.perf_counter()
                model(h, hv, cat, am, plans)
                dt = 1e3 * (time.perf_counter() - t0)
            if i >= a.warmup:
                times[name].append(dt)
    out = {"what": "ms per call of the shipped default, N=30, K=5, 2 threads, the two modes interleaved in one process",
           "calls": a.calls, "warmup": a.warmup,
           "median_ms": {m: round(statistics.median(v), 3) for m, v in times.items()},
           "median_round_ratio_inference_over_no_grad": round(statistics.median(
               i / n for n, i in zip(times["no_grad"], times["inference_mode"])), 3)}
    print(json.dumps(out, indent=1))
    if a.json:
        write_json(a.json, out)  # whole or not at all (epgsim.atomic)


if __name__ == "__main__":
    main()
