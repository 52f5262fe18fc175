"""What the counterfactual branches' truth depends on: narrowed branch tails (`epgsim bench tail`),
the drivers' random noise (`epgsim bench noise`), and state reloads against forks (`epgsim bench
reload`)."""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path
from typing import Callable

from epgsim.scenario import load_scenario
from epgsim.sim import KEEP, STEP_S


def _keeping_decisions(sc, seeds: tuple[int, ...], every_s: float):
    """Along `epgsim run`'s world with the ego keeping its lane, every ``every_s`` from the
    first decision (3 s of history) while 5 s of future fit: (seed, the main line's backend,
    its scenes so far). The backend is closed after each seed."""
    from epgsim.closedloop import run_backend
    from epgsim.data.windows import N_FUTURE, N_HISTORY

    every = round(every_s / STEP_S)
    n_steps = round(sc.duration_s / STEP_S)
    for seed in seeds:
        root = run_backend(sc)
        try:
            scenes = [root.reset(seed)]
            k = 0
            while k + N_FUTURE <= n_steps:
                if k >= N_HISTORY - 1 and (k - (N_HISTORY - 1)) % every == 0:
                    yield seed, root, scenes
                scenes.append(root.step(KEEP))
                k += 1
        finally:
            root.close()


def bench_branch_tail(scenario: str | Path, seeds: tuple[int, ...] = (101, 102), every_s: float = 2.0,
                      log: Callable[[str], None] = print) -> dict:
    """What the run world's narrowed branch tails (`epgsim.closedloop.FAR_AHEAD_M`) change, and save.

    Along a main line that keeps its lane, at every ``every_s`` from the first decision, the
    counterfactual step is taken twice from the same state, in this process: the branches
    played in full, and narrowed after the replanning period (1 s) as `epgsim run` plays them.
    Compared: the neighbours' true futures after the narrowing (before it they must be equal),
    the true plan effect (plan minus `keep`), the true safety and score of every plan and the
    oracle's choice; and the wall time of the two steps (same host, same moments). The control
    narrows twice as far ahead, beyond any physical reach in 4 s: what it changes is the random
    draws alone (SUMO draws per lane, front to back, so a removed vehicle shifts those behind it)."""
    import numpy as np

    from epgsim.branching import BranchRunner
    from epgsim.closedloop import FAR_AHEAD_M, start_counterfactual_step
    from epgsim.evaluate.scoring import best_plan
    from planners.base import load_planner

    sc = load_scenario(scenario)
    planner = load_planner(sc.planner, sc)
    period = round(1.0 / STEP_S)
    dev_before, dev_after, dev_control, eff_dev, eff_true, beh_dev, beh_true = [], [], [], [], [], [], []
    score_diff, oracle_same, ttc_flips, col_flips, plans_n, ms_full, ms_narrow = [], [], 0, 0, 0, [], []
    runner = BranchRunner()
    for seed, root, scenes in _keeping_decisions(sc, seeds, every_s):
        t0 = time.perf_counter()
        full = start_counterfactual_step(root, scenes, sc, planner, "library", {}, (), runner).finish()
        t1 = time.perf_counter()
        narrow = start_counterfactual_step(root, scenes, sc, planner, "library", {}, (), runner,
                                           snapshot_at=period).finish()
        t2 = time.perf_counter()
        ms_full.append(1000 * (t1 - t0))
        ms_narrow.append(1000 * (t2 - t1))
        # the control: twice as far ahead, where the traffic cannot matter at all
        root.far_ahead_m = 2 * FAR_AHEAD_M
        try:
            far = start_counterfactual_step(root, scenes, sc, planner, "library", {}, (), runner,
                                            snapshot_at=period).finish()
        finally:
            root.far_ahead_m = FAR_AHEAD_M
        vc = full.true_valid & far.true_valid
        vc[:, 0] = False
        dev_control.append(np.linalg.norm(full.true - far.true, axis=-1)[:, :, period:][vc[:, :, period:]])
        v = full.true_valid & narrow.true_valid
        v[:, 0] = False  # the ego: its path is the plan in both
        d = np.linalg.norm(full.true - narrow.true, axis=-1)
        dev_before.append(d[:, :, :period][v[:, :, :period]])
        dev_after.append(d[:, :, period:][v[:, :, period:]])
        kk = full.plan_names.index("keep")
        behind = full.window.history[:, -1, 0] < 0
        for j in range(len(full.plan_names)):
            if j == kk:
                continue
            both = v[j] & v[kk]
            ef, en = full.true[j] - full.true[kk], narrow.true[j] - narrow.true[kk]
            e, m = np.linalg.norm(en - ef, axis=-1), np.linalg.norm(ef, axis=-1)
            eff_dev.append(e[both])
            eff_true.append(m[both])
            beh_dev.append(e[both & behind[:, None]])
            beh_true.append(m[both & behind[:, None]])
        sf, sn = full.scores["true"], narrow.scores["true"]
        score_diff.append(np.abs(sf - sn))
        names = list(full.plan_names)
        oracle_same.append(best_plan(dict(zip(names, sf.tolist())))
                           == best_plan(dict(zip(names, sn.tolist()))))
        for a, b in zip(full.safety["true"], narrow.safety["true"]):
            ttc_flips += a.ttc_violation != b.ttc_violation
            col_flips += a.collided != b.collided
        plans_n += len(names)
        log(f"seed {seed} t = {full.t_s:.1f} s: {ms_full[-1]:.0f} ms in full, {ms_narrow[-1]:.0f} ms narrowed")
    cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0)  # noqa: E731
    mean = lambda parts: round(float(cat(parts).mean()), 4) if cat(parts).size else None  # noqa: E731
    return {
        "what": "the counterfactual step with branches in full against narrowed after 1 s (vehicles "
                f"{FAR_AHEAD_M:.0f} m ahead of the ego's position at the decision taken out), same states",
        "scenario": str(scenario), "seeds": list(seeds), "every_s": every_s, "decisions": len(ms_full),
        "plans": plans_n, "far_ahead_m": FAR_AHEAD_M,
        "neighbour_deviation_before_narrowing_max_m": round(float(cat(dev_before).max()), 6) if cat(dev_before).size else None,
        "neighbour_deviation_after_narrowing_mean_m": mean(dev_after),
        "neighbour_deviation_after_narrowing_p95_m": round(float(np.percentile(cat(dev_after), 95)), 4),
        "neighbour_deviation_after_narrowing_max_m": round(float(cat(dev_after).max()), 3),
        "control_far_ahead_m": 2 * FAR_AHEAD_M,
        "control_neighbour_deviation_mean_m": mean(dev_control),
        "plan_effect_deviation_mean_m": mean(eff_dev), "true_plan_effect_mean_m": mean(eff_true),
        "plan_effect_behind_deviation_mean_m": mean(beh_dev), "true_plan_effect_behind_mean_m": mean(beh_true),
        "true_score_abs_difference_mean": mean(score_diff),
        "true_score_abs_difference_max": round(float(cat(score_diff).max()), 4),
        "oracle_choice_same_fraction": round(float(np.mean(oracle_same)), 4),
        "plans_ttc_violation_flipped": int(ttc_flips), "plans_collision_flipped": int(col_flips),
        "median_ms_full": round(statistics.median(ms_full), 1),
        "median_ms_narrowed": round(statistics.median(ms_narrow), 1),
        "median_ratio_narrowed_over_full": round(statistics.median(n / f for n, f in zip(ms_narrow, ms_full)), 3),
        "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
    }


def bench_noise(scenario: str | Path, seeds: tuple[int, ...] = (101, 102, 103), every_s: float = 5.0,
                other_seed_offset: int = 10007, log: Callable[[str], None] = print) -> dict:
    """How much of the true plan effect is the traffic's own randomness: along a main line that
    keeps its lane, every ``every_s`` from the first decision, the counterfactual step (every
    plan of the scenario played for 5 s, branches in full) is taken twice from the same state:
    as `epgsim run` takes it, and with the simulation reloaded under another RNG seed
    (`SumoBackend.reseeded`): the same vehicles, positions and speeds, other driver noise.

    Measured, with the averages of `epgsim.closedloop.report.counterfactual_errors` (mean over the valid
    points of the window's neighbours, each plan against `keep`; "behind": neighbours behind
    the ego at the decision): the true plan effect |A_k - A_keep|; how far the other noise
    moves the `keep` future, |B_keep - A_keep|; and how far it moves the plan effect itself,
    |(B_k - B_keep) - (A_k - A_keep)|. A predictor of the plan effect that were exact under one
    draw of the noise would have that last error under the other; one that predicted the
    expected effect, about 1/sqrt(2) of it (for Gaussian noise exactly)."""
    import numpy as np

    from epgsim.branching import BranchRunner
    from epgsim.closedloop import start_counterfactual_step
    from planners.base import load_planner

    sc = load_scenario(scenario)
    planner = load_planner(sc.planner, sc)
    parts: dict[str, list] = {k: [] for k in ("effect", "effect_behind", "keep_moved", "keep_moved_behind",
                                              "effect_moved", "effect_moved_behind")}
    decisions = 0
    runner = BranchRunner()
    for seed, root, scenes in _keeping_decisions(sc, seeds, every_s):
        a = start_counterfactual_step(root, scenes, sc, planner, "library", {}, (), runner).finish()
        other = root.reseeded(seed + other_seed_offset)
        try:
            b = start_counterfactual_step(other, scenes, sc, planner, "library", {}, (), runner).finish()
        finally:
            other.close()
        v = a.true_valid & b.true_valid
        v[:, 0] = False  # the ego: its path is the plan in both
        behind = (a.window.history[:, -1, 0] < 0)[:, None]
        kk = a.plan_names.index("keep")
        moved = np.linalg.norm(b.true[kk] - a.true[kk], axis=-1)
        parts["keep_moved"].append(moved[v[kk]])
        parts["keep_moved_behind"].append(moved[v[kk] & behind])
        for j in range(len(a.plan_names)):
            if j == kk:
                continue
            both = v[j] & v[kk]
            ea, eb = a.true[j] - a.true[kk], b.true[j] - b.true[kk]
            m, d = np.linalg.norm(ea, axis=-1), np.linalg.norm(eb - ea, axis=-1)
            parts["effect"].append(m[both])
            parts["effect_behind"].append(m[both & behind])
            parts["effect_moved"].append(d[both])
            parts["effect_moved_behind"].append(d[both & behind])
        decisions += 1
        log(f"seed {seed} t = {a.t_s:.1f} s: keep moved {moved[v[kk]].mean() if v[kk].any() else 0:.2f} m")
    mean = {k: round(float(np.concatenate(p).mean()), 4) if p and np.concatenate(p).size else None
            for k, p in parts.items()}
    ratio = lambda a, b: round(a / b, 4) if a is not None and b else None  # noqa: E731
    return {
        "what": "the true futures of every plan from the same states, played as `epgsim run` plays them and "
                "reloaded under another RNG seed (other driver noise), main line keeping its lane",
        "scenario": str(scenario), "seeds": list(seeds), "other_seed_offset": other_seed_offset,
        "every_s": every_s, "decisions": decisions,
        "true_plan_effect_mean_m": mean["effect"], "true_plan_effect_behind_mean_m": mean["effect_behind"],
        "keep_moved_by_noise_mean_m": mean["keep_moved"], "keep_moved_by_noise_behind_mean_m": mean["keep_moved_behind"],
        "plan_effect_moved_by_noise_mean_m": mean["effect_moved"],
        "plan_effect_moved_by_noise_behind_mean_m": mean["effect_moved_behind"],
        "plan_effect_moved_by_noise_behind_share": ratio(mean["effect_moved_behind"], mean["effect_behind"]),
        "expected_effect_predictor_error_behind_share": ratio(
            None if mean["effect_moved_behind"] is None else mean["effect_moved_behind"] / 2 ** 0.5, mean["effect_behind"]),
        "sumo": _sumo_version(),
    }


def _lateral_stats(scenes) -> tuple[int, int, float]:
    """(lane switches, steps with a lateral move over 0.3 m, the largest lateral move [m]) of
    the vehicles other than the ego, over consecutive Scenes (0.2 s apart)."""
    import numpy as np

    ys: dict[int, list[float]] = {}
    lanes: dict[int, list[int]] = {}
    for s in scenes:
        for vid, y, lane in zip(s.ids.tolist(), s.xy[:, 1].tolist(), s.lane.tolist()):
            if vid != s.ego_id:
                ys.setdefault(vid, []).append(y)
                lanes.setdefault(vid, []).append(lane)
    switches = sum(int(np.count_nonzero(np.diff(v))) for v in lanes.values())
    moves = [np.abs(np.diff(v)) for v in ys.values() if len(v) > 1]
    jumps = sum(int((m > 0.3).sum()) for m in moves)
    return switches, jumps, round(max((float(m.max()) for m in moves), default=0.0), 3)


def bench_reload(scenario: str | Path, seeds: tuple[int, ...] = (101, 102), seconds: float = 30.0,
                 every_s: float = 1.0, log: Callable[[str], None] = print) -> dict:
    """Why `epgsim run` branches by fork (`epgsim.branching.nodes`): the run world's traffic, the ego
    keeping, played without interruption in a node and, in this process, with a save and
    reload (`SumoBackend.rebase`) every ``every_s``, as a closed loop on state files does at
    every decision. SUMO restarts a lane change under way after a reload (eclipse-sumo/sumo
    #2380): counted are the other vehicles' lane switches and lateral moves over 0.3 m in one
    0.2 s step in the vehicles the Scenes hold (within 100 m of the ego)."""
    from epgsim.branching.nodes import NodeRunner
    from epgsim.closedloop import run_backend

    sc = load_scenario(scenario)
    n = round(seconds / STEP_S)
    every = round(every_s / STEP_S)
    rows = []
    for seed in seeds:
        world = run_backend(sc)
        try:
            with NodeRunner(1) as runner:
                first = runner.reset(world, seed)
                live = [first.result()] + runner.advance(first.handle(), [KEEP] * n).result()
        finally:
            world.close()
        b = run_backend(sc)
        try:
            reloaded = [b.reset(seed)]
            for i in range(1, n + 1):
                reloaded.append(b.step(KEEP))
                if i % every == 0:
                    b.rebase()
        finally:
            b.close()
        row = {"seed": seed}
        for name, scenes in (("uninterrupted", live), ("reloaded", reloaded)):
            sw, jumps, largest = _lateral_stats(scenes)
            row[name] = {"lane_switches": sw, "lateral_moves_over_0_3_m": jumps, "largest_lateral_move_m": largest}
        rows.append(row)
        log(f"seed {seed}: uninterrupted {row['uninterrupted']}, reloaded every {every_s} s {row['reloaded']}")
    total = lambda kind, key: sum(r[kind][key] for r in rows)  # noqa: E731
    return {
        "what": f"other vehicles' lane changes in {seconds:.0f} s of the run world (ego keeping), played "
                f"uninterrupted and with a state save and reload every {every_s} s",
        "scenario": str(scenario), "seeds": list(seeds), "seconds": seconds, "reload_every_s": every_s,
        "per_seed": rows,
        "uninterrupted": {k: total("uninterrupted", k) for k in ("lane_switches", "lateral_moves_over_0_3_m")},
        "reloaded": {k: total("reloaded", k) for k in ("lane_switches", "lateral_moves_over_0_3_m")},
        "sumo": _sumo_version(),
    }


def _sumo_version() -> str:
    try:
        from importlib.metadata import version

        return version("eclipse-sumo")
    except Exception:  # noqa: BLE001 - informative only
        return "unknown"
