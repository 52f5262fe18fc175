"""Latency of one EPG-MGCN call on a synthetic highway scene (`epgsim bench predict`).

K=1 and K=5 calls are interleaved so that a busy machine slows both alike; medians over the
timed calls after a warm-up."""

from __future__ import annotations

import time

import numpy as np
import torch

from epgsim.core import N_FUTURE, N_HISTORY, STEP_S
from epgsim.predict.model import EPGMGCN, ModelConfig


def synthetic_scene(n_agents: int = 30, n_plans: int = 10, seed: int = 0):
    """history (1, N, 16, 2), history_valid, category, agent_mask and plans (1, K, 25, 2):
    agents at 20-30 m/s on 4 lanes within +/-27 m of the ego."""
    rng = np.random.default_rng(seed)
    lane = rng.integers(0, 4, n_agents)
    x0 = rng.uniform(-27, 27, n_agents)
    x0[0], lane[0] = 0.0, 1
    speed = rng.uniform(20, 30, n_agents)
    t = (np.arange(N_HISTORY) - (N_HISTORY - 1)) * STEP_S
    hist = np.stack([x0[:, None] + speed[:, None] * t, np.broadcast_to(3.7 * (lane - 1.0)[:, None], (n_agents, N_HISTORY))], -1)
    hist = hist - hist[0, -1]
    tf = np.arange(1, N_FUTURE + 1) * STEP_S
    v = rng.uniform(18, 30, n_plans)
    lat = rng.choice([-3.7, 0.0, 3.7], n_plans)
    plans = np.stack([np.stack([v[k] * tf, lat[k] * np.clip(tf / 3.0, 0, 1)], -1) for k in range(n_plans)])
    f32 = lambda a: torch.tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    return (f32(hist[None]), torch.ones(1, n_agents, 16, dtype=torch.bool),
            torch.tensor(rng.integers(0, 3, (1, n_agents))), torch.ones(1, n_agents, dtype=torch.bool),
            f32(plans[None]))


def measure(model: torch.nn.Module, n_agents: int = 30, n_calls: int = 50, warmup: int = 10,
            ks: tuple[int, ...] = (1, 5)) -> dict[int, float]:
    """{K: median ms per call}; the K values are interleaved call by call."""
    h, hv, cat, am, plans = synthetic_scene(n_agents, max(ks))
    times: dict[int, list[float]] = {k: [] for k in ks}
    model.eval()
    with torch.inference_mode():  # as `epgsim.predict.base.TorchPredictor` calls the model
        for i in range(warmup + n_calls):
            for k in ks:
                t0 = time.perf_counter()
                model(h, hv, cat, am, plans[:, :k])
                if i >= warmup:
                    times[k].append(time.perf_counter() - t0)
    return {k: 1e3 * float(np.median(v)) for k, v in times.items()}


def measure_call(model: torch.nn.Module, n_agents: int = 30, k: int = 5, n_calls: int = 50,
                 warmup: int = 10) -> dict[str, float]:
    """The whole predictor call as the closed loop makes it (`TorchPredictor.predict`: one
    window's numpy arrays in, the K futures as float64 numpy out) against the model's forward
    alone on the same scene, interleaved call by call (which goes first alternates, so neither
    always finds the other's warm caches): median ``call_ms`` and ``forward_ms``."""
    from epgsim.predict.base import TorchPredictor

    h, hv, cat, am, plans = synthetic_scene(n_agents, k)
    window = {"history": h[0].numpy().astype(np.float64), "history_valid": hv[0].numpy(),
              "category": cat[0].numpy(), "agent_mask": am[0].numpy()}
    plans_np = plans[0].numpy().astype(np.float64)
    predictor = TorchPredictor(model)
    times: dict[str, list[float]] = {"call_ms": [], "forward_ms": []}
    with torch.inference_mode():
        calls = {"call_ms": lambda: predictor.predict(window, plans_np), "forward_ms": lambda: model(h, hv, cat, am, plans)}
        for i in range(warmup + n_calls):
            for key in (("call_ms", "forward_ms") if i % 2 == 0 else ("forward_ms", "call_ms")):
                t0 = time.perf_counter()
                calls[key]()
                if i >= warmup:
                    times[key].append(time.perf_counter() - t0)
    return {key: 1e3 * float(np.median(v)) for key, v in times.items()}


def bench_predict(checkpoint: str = "default", threads: int = 2, calls: int = 60,
                  agents: tuple[int, ...] = (10, 30, 60), ks: tuple[int, ...] = (1, 3, 5, 10),
                  repeats: int = 1) -> dict:
    """`epgsim bench predict`: ms per call for N agents and K plans in one batch (JSON
    ``ms.<N>.<K>``: the model's forward on torch tensors), CPU, ``threads`` threads, median of
    ``calls`` calls after warm-up; ``predictor_call_n30_k5``: `measure_call`, the whole numpy-in,
    numpy-out call at N = 30, K = 5, beside the forward in the same loop. With
    ``repeats`` > 1 the whole grid is measured that many times, one after the other: ``ms`` is
    then the median over the runs of each run's median (each run in ``runs_ms``), and the
    K=5 / K=1 ratio the median of the runs' ratios (a run's K values are interleaved, so its
    ratio is the paired one)."""
    from epgsim.predict import checkpoint as ck

    torch.set_num_threads(threads)
    path = ck.resolve(checkpoint)
    if path.is_file():
        model, cfg, _ = ck.load(path)
        source = str(checkpoint)
    else:
        torch.manual_seed(0)
        cfg = ModelConfig()
        model, source = EPGMGCN(cfg), "untrained default ModelConfig (no checkpoint file)"
    out = {"threads": threads, "calls": calls, "repeats": repeats, "model": source, "hidden": cfg.hidden, "ms": {}}
    runs, call_runs = [], []
    for _ in range(repeats):
        run = {}
        for n in agents:
            ms = measure(model, n, calls, ks=ks)
            run[str(n)] = {str(k): round(v, 3) for k, v in ms.items()}
        runs.append(run)
        call_runs.append({key: round(v, 3) for key, v in measure_call(model, 30, 5, calls).items()})
    out["ms"] = {n: {k: round(float(np.median([r[n][k] for r in runs])), 3) for k in row} for n, row in runs[0].items()}
    if repeats > 1:
        out["runs_ms"] = runs
    # N = 30, K = 5: the whole `TorchPredictor.predict` call beside the forward that ``ms`` times
    out["predictor_call_n30_k5"] = {key: round(float(np.median([r[key] for r in call_runs])), 3)
                                    for key in ("call_ms", "forward_ms")}
    if repeats > 1:
        out["predictor_call_n30_k5"]["runs"] = call_runs
    if "30" in out["ms"] and {"1", "5"} <= set(out["ms"]["30"]):
        out["k5_over_k1_at_n30"] = round(float(np.median([r["30"]["5"] / r["30"]["1"] for r in runs])), 3)
    return out
