"""Benchmarks that write JSON under results/ (speed targets are measured here, not in tests)."""

from __future__ import annotations

import platform
import statistics
import time
from pathlib import Path
from typing import Callable

from epgsim.scenario import load_scenario
from epgsim.sim import KEEP, STEP_S, make_backend

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
SIM_SCENARIOS = {"sumo": ["us101_onramp", "i80_congested"], "highway_env": ["highway_env_mixed"]}


def _activate(backend) -> None:
    """Load a backend's state outside the timed region (SUMO reloads lazily)."""
    activate = getattr(backend, "activate", None)
    if activate is not None:
        activate()


def _bench_one(path: Path, steps: int, reps: int) -> dict:
    sc = load_scenario(path)
    env = make_backend(sc)
    try:
        scene = env.reset(sc.seed)
        for _ in range(10):
            scene = env.step(KEEP)
        epg, bare, ratios = [], [], []
        for _ in range(reps):
            twin = env.branch()
            _activate(env)
            t0 = time.perf_counter()
            for _ in range(steps):
                scene = env.step(KEEP)
            t_epg = time.perf_counter() - t0
            _activate(twin)
            t0 = time.perf_counter()
            for _ in range(steps):
                twin.bare_step()
            t_bare = time.perf_counter() - t0
            twin.close()
            sim_s = steps * STEP_S
            epg.append(sim_s / t_epg)
            bare.append(sim_s / t_bare)
            ratios.append(t_bare / t_epg)
        return {
            "vehicles": len(scene),
            "epgsim_sim_s_per_s": statistics.median(epg),
            "bare_sim_s_per_s": statistics.median(bare),
            "ratio": statistics.median(ratios),
            "runs": reps,
            "steps_per_run": steps,
        }
    finally:
        env.close()


def bench_sim(quick: bool = False, log: Callable[[str], None] = print) -> dict:
    """Per backend: epgsim's loop (`step`, Scene extraction included) against the bare loop
    (libsumo stepping / highway-env road.act+road.step), in the same run, alternating;
    medians over runs, the ratio taken run by run."""
    steps, reps = (40, 3) if quick else (150, 5)
    out: dict = {"quick": quick, "machine": platform.processor() or platform.machine(),
                 "python": platform.python_version(), "backends": {}}
    for backend, names in SIM_SCENARIOS.items():
        per = {}
        for name in names[:1] if quick else names:
            per[name] = r = _bench_one(SCENARIO_DIR / f"{name}.yaml", steps, reps)
            log(f"{backend:<12} {name:<20} {r['vehicles']:>4} vehicles  epgsim {r['epgsim_sim_s_per_s']:7.1f}  "
                f"bare {r['bare_sim_s_per_s']:7.1f} sim-s/s  ratio {r['ratio']:.2f}")
        out["backends"][backend] = {
            "epgsim_sim_s_per_s": statistics.median(r["epgsim_sim_s_per_s"] for r in per.values()),
            "bare_sim_s_per_s": statistics.median(r["bare_sim_s_per_s"] for r in per.values()),
            "ratio": statistics.median(r["ratio"] for r in per.values()),
            "scenarios": per,
        }
    return out
