"""Speed benchmarks: simulated seconds per wall second (`epgsim bench sim`), windows per second
(`epgsim bench generate`), the wall time of `epgsim run` (`epgsim bench run`), and the host's
CPU counters they record (steal)."""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path
from typing import Callable

from epgsim.scenario import load_scenario
from epgsim.sim import KEEP, STEP_S, make_backend, warmup_seconds

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"
SIM_SCENARIOS = {"sumo": ["us101_onramp", "i80_congested"], "highway_env": ["highway_env_mixed"]}


def cpu_ticks(stat: str = "/proc/stat") -> list[int] | None:
    """The machine's CPU time counters (the ``cpu`` line of /proc/stat: user, nice, system,
    idle, iowait, irq, softirq, steal, ...), or None where there is no such file."""
    try:
        with open(stat) as f:
            first = f.readline().split()
    except OSError:
        return None
    return [int(v) for v in first[1:]] if first and first[0] == "cpu" else None


def steal_fraction(before: list[int] | None, after: list[int] | None) -> float | None:
    """Share of the CPU time between two `cpu_ticks` readings that the hypervisor gave to other
    machines (steal): a benchmark taken while it is high ran on a slowed host. None when unknown."""
    if before is None or after is None or len(before) < 8 or len(after) < 8:
        return None
    d = [a - b for a, b in zip(after[:8], before[:8])]
    total = sum(d)
    return round(d[7] / total, 4) if total > 0 else None


def _activate(backend) -> None:
    """Load a backend's state outside the timed region (SUMO reloads lazily)."""
    backend.activate()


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


GEN_SCENARIOS = {"sumo": "us101_onramp", "highway_env": "highway_env_mixed"}


def bench_generate(quick: bool = False, log: Callable[[str], None] = print, workdir: str | None = None) -> dict:
    """Per backend: windows per wall second of `generate` with 1 and 2 workers, and the
    simulated seconds per wall second of generation next to the bare simulator doing the same
    simulation (`bare_episode`: warm-up, main line and branches), in the same run."""
    import shutil
    import tempfile

    from epgsim.data.episodes import bare_episode, simulated_seconds
    from epgsim.data.generate import episode_seed, generate

    duration = 20.0 if quick else 40.0
    eps = {1: 2, 2: 4} if quick else {1: 3, 2: 6}
    root = Path(workdir or tempfile.mkdtemp(prefix="epgsim-bench-gen-"))
    out: dict = {"quick": quick, "duration_s_per_episode": duration, "backends": {}}
    try:
        for backend, name in GEN_SCENARIOS.items():
            path = SCENARIO_DIR / f"{name}.yaml"
            sc = load_scenario(path, overrides={"duration_s": duration})
            r: dict = {"scenario": name}
            for workers, n in eps.items():
                m = generate(sc, str(path), root / f"{backend}-{workers}", n, sc.seed, workers=workers, progress=False)
                r[f"windows_per_s_{workers}w"] = m["total_windows"] / m["wall_s"]
                r[f"wall_s_{workers}w"] = m["wall_s"]
                r[f"episodes_{workers}w"] = n
                if workers == 1:
                    t0 = time.perf_counter()
                    for i in range(n):
                        bare_episode(sc, episode_seed(sc.seed, i))
                    bare_wall = time.perf_counter() - t0
                    sim_s = n * (simulated_seconds(sc) + warmup_seconds(sc))
                    r["generation_sim_s_per_s"] = sim_s / m["wall_s"]
                    r["bare_sim_s_per_s"] = sim_s / bare_wall
                    r["ratio"] = bare_wall / m["wall_s"]
            r["speedup_2w"] = r["windows_per_s_2w"] / r["windows_per_s_1w"]
            out["backends"][backend] = r
            log(f"{backend:<12} {r['windows_per_s_1w']:7.1f} windows/s (1 worker) {r['windows_per_s_2w']:7.1f} (2 workers, "
                f"x{r['speedup_2w']:.2f}); generation {r['generation_sim_s_per_s']:.1f} vs bare {r['bare_sim_s_per_s']:.1f} "
                f"sim-s/s, ratio {r['ratio']:.2f}")
    finally:
        if workdir is None:
            shutil.rmtree(root, ignore_errors=True)
    return out


def _run_once(scenario: str | Path, out: Path, workers: int | None, seconds: float | None) -> tuple[float, dict]:
    """One fresh ``epgsim run`` process: (its wall time [s], its summary.json, with ``cpu_s``: the
    CPU time, user + system, of that process and every process it waited for)."""
    import json
    import resource
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "epgsim.cli", "run", str(scenario), "--out", str(out)]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    if seconds is not None:
        cmd += ["--seconds", f"{seconds:g}"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    total = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError(f"epgsim run failed ({p.returncode}):\n{p.stderr[-2000:]}")
    summary = json.loads((out / "summary.json").read_text())
    summary["cpu_s"] = round(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, 2)
    return total, summary


def _medians(totals: list[float], loops: list[float], summaries: list[dict]) -> dict:
    cpu = [s.pop("cpu_s") for s in summaries if "cpu_s" in s]
    out = {
        "wall_s": [round(t, 2) for t in totals], "median_wall_s": round(statistics.median(totals), 2),
        "closed_loop_s": loops, "median_closed_loop_s": round(statistics.median(loops), 2),
    }
    if cpu:
        out.update(cpu_s=cpu, median_cpu_s=round(statistics.median(cpu), 2))
    out.update(decisions=summaries[0]["decisions"], identical_summaries=all(s == summaries[0] for s in summaries))
    return out


def _machine() -> dict:
    return {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "python": platform.python_version()}


def backend_twin(scenario: str | Path, backend: str) -> Path:
    """A copy of the scenario file with its ``backend`` set, next to it (hidden, ``.NAME.BACKEND-PID.yaml``,
    so that what the scenario names relative to its directory stays found); the caller removes it."""
    import yaml

    from epgsim.inputs import load_yaml

    src = Path(scenario)
    data = load_yaml(src)
    data["backend"] = backend
    twin = src.parent / f".{src.stem}.{backend}-{os.getpid()}.yaml"
    twin.write_text(yaml.safe_dump(data, sort_keys=False))
    return twin


def bench_run(scenario: str | Path, repeats: int = 3, workers: int | None = None,
              log: Callable[[str], None] = print, backends: list[str] | None = None,
              seconds: float | None = None) -> dict:
    """Wall time of the whole ``epgsim run FILE`` command (a fresh process each time: start-up,
    checkpoint, warm-up, closed loop, figures), ``repeats`` times; medians, and whether every
    repeat wrote the same summary (wall times aside). ``seconds``: ``epgsim run --seconds``.

    ``backends`` (names of `epgsim.sim.BACKENDS`): the same scenario on each backend (its
    ``backend`` field set, `backend_twin`), played in turns (A, B, A, B, ...: the host's slow and
    fast moments fall on all alike); medians per backend under ``backends`` and, for each backend
    after the first, its medians divided by the first one's under ``ratios`` ("B/A")."""
    import tempfile

    if backends:
        return _bench_backends(scenario, repeats, workers, log, backends, seconds)
    totals, loops, summaries = [], [], []
    with tempfile.TemporaryDirectory(prefix="epgsim-bench-run-") as tmp:
        for i in range(repeats):
            total, s = _run_once(scenario, Path(tmp) / f"run{i}", workers, seconds)
            totals.append(total)
            loops.append(s.pop("wall_s"))
            summaries.append(s)
            log(f"run {i + 1}/{repeats}: {total:.1f} s wall ({loops[-1]:.1f} s in the closed loop), "
                f"{s['decisions']} decisions")
    m = _medians(totals, loops, summaries)
    duration = seconds if seconds is not None else load_scenario(scenario).duration_s
    return {"scenario": str(scenario), "repeats": repeats, "workers": workers, "wall_s": m["wall_s"],
            "median_wall_s": m["median_wall_s"], "closed_loop_s": loops,
            "median_closed_loop_s": m["median_closed_loop_s"], "decisions": m["decisions"], "duration_s": duration,
            "identical_summaries": m["identical_summaries"], **_machine()}


def _bench_backends(scenario: str | Path, repeats: int, workers: int | None, log: Callable[[str], None],
                    backends: list[str], seconds: float | None) -> dict:
    import tempfile

    load_before = _load_average()
    runs: dict[str, tuple[list, list, list]] = {b: ([], [], []) for b in backends}
    order: list[str] = []
    twins = {}
    try:
        for b in backends:
            twins[b] = backend_twin(scenario, b)
        with tempfile.TemporaryDirectory(prefix="epgsim-bench-run-") as tmp:
            for i in range(repeats):
                for b in backends:
                    total, s = _run_once(twins[b], Path(tmp) / f"{b}-{i}", workers, seconds)
                    totals, loops, summaries = runs[b]
                    totals.append(total)
                    loops.append(s.pop("wall_s"))
                    summaries.append(s)
                    order.append(b)
                    log(f"{b} run {i + 1}/{repeats}: {total:.1f} s wall ({loops[-1]:.1f} s in the closed loop, "
                        f"{s.get('cpu_s', float('nan')):.1f} s CPU), {s['decisions']} decisions")
    finally:
        for twin in twins.values():
            twin.unlink(missing_ok=True)
    per = {b: _medians(*runs[b]) for b in backends}
    first = backends[0]
    ratios = {f"{b}/{first}": {
        "median_wall_s": round(per[b]["median_wall_s"] / per[first]["median_wall_s"], 3),
        "median_closed_loop_s": round(per[b]["median_closed_loop_s"] / per[first]["median_closed_loop_s"], 3),
        **({"median_cpu_s": round(per[b]["median_cpu_s"] / per[first]["median_cpu_s"], 3)}
           if "median_cpu_s" in per[b] and "median_cpu_s" in per[first] else {}),
        "decisions": round(per[b]["decisions"] / per[first]["decisions"], 3),
    } for b in backends[1:]}
    duration = seconds if seconds is not None else load_scenario(scenario).duration_s
    return {"scenario": str(scenario), "repeats": repeats, "workers": workers, "duration_s": duration,
            "order": order, "backends": per, "ratios": ratios,
            "host_load_average_1min": {"before": load_before, "after": _load_average()}, **_machine()}


def _load_average() -> float | None:
    """The host's 1-minute load average (runnable processes; this machine's cores: `os.cpu_count`)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None
