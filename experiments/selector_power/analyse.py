"""The analysis fixed in plan.txt: two `epgsim seeds` directories of the same seeds, one per
checkpoint (A, B); per selector the totals over the seeds, and per-seed paired differences of
(collisions + TTC violations) with a two-sided sign test and a 95% bootstrap interval of the mean
difference over seeds (10,000 resamples, numpy seed 0). Added after the runs, and so not part of
plan.txt's analysis: the same comparison state for state (`safety_all_states.py`'s choices at every
state any selector reached: epg_mgcn's and cv's choices judged at the same states; an exact McNemar
test over the states where one choice is unsafe on its true branch and the other is not, which
treats consecutive decisions of one conflict as independent, and so also a sign test by seed).

    .venv/bin/python experiments/selector_power/analyse.py default=data/power_default \
        guided=data/power_guided > results/benchmarks/selector_power/analysis.txt
"""

import csv
import json
import sys
from math import comb
from pathlib import Path

import numpy as np

SELECTORS = ("epg_mgcn", "cv", "keep", "oracle")


def per_seed(root: Path) -> dict[int, dict]:
    out = {}
    for d in sorted(root.glob("seed-*")):
        s = json.loads((d / "summary.json").read_text())
        out[int(s["seed"])] = s["selectors"]
    return out


def events(sel: dict) -> int:
    return int(sel["collisions"]) + int(sel["ttc_violations"])


def sign_p(a: int, b: int) -> float:
    """Two-sided exact binomial p of a successes against b (p = 1/2): the sign test, and McNemar's."""
    n, k = a + b, min(a, b)
    return 1.0 if n == 0 else min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2 ** n)


def sign_test(diff: np.ndarray) -> tuple[int, int, float]:
    """(seeds where the first is worse, where it is better, two-sided p) over the nonzero diffs."""
    worse, better = int((diff > 0).sum()), int((diff < 0).sum())
    return worse, better, sign_p(worse, better)


def bootstrap(diff: np.ndarray, n: int = 10_000) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    means = diff[rng.integers(0, len(diff), (n, len(diff)))].mean(1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def compare(label: str, a: np.ndarray, b: np.ndarray) -> None:
    d = a - b
    worse, better, p = sign_test(d)
    lo, hi = bootstrap(d)
    print(f"{label}: mean difference {d.mean():+.3f} events per seed (95% bootstrap {lo:+.3f} .. {hi:+.3f}); "
          f"first worse on {worse} seeds, better on {better}, equal on {len(d) - worse - better}; sign test p = {p:.3f}")


def unsafe_states(root: Path, a: str, b: str) -> tuple[int, list[tuple[int, float, str, str]]]:
    """(states, the discordant ones as (seed, t_s, group, which selector's choice alone is unsafe)):
    unsafe = collides or breaks the TTC bound on its true branch (`safety_all_states.py`'s rule)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "closed_loop"))
    from safety_all_states import TTC_BOUND_S, choice

    n, discordant = 0, []
    for f in sorted(root.glob("seed-*/decisions.csv")):
        seed = int(f.parent.name.split("-")[1])
        groups: dict = {}
        for r in csv.DictReader(f.open()):
            groups.setdefault((float(r["t_s"]), r["selectors"]), []).append(r)
        for (t, group), rows in sorted(groups.items()):
            by_plan = {r["plan"]: r for r in rows}
            bad = []
            for sel in (a, b):
                r = by_plan[choice(sel, rows)]
                bad.append(r["true_collision"] == "1" or float(r["true_min_ttc_s"]) < TTC_BOUND_S)
            n += 1
            if bad[0] != bad[1]:
                discordant.append((seed, t, group, a if bad[0] else b))
    return n, discordant


def main(args: list[str]) -> None:
    runs = {}
    for a in args:
        name, path = a.split("=", 1)
        runs[name] = per_seed(Path(path))
    names = list(runs)
    seeds = sorted(set.intersection(*(set(r) for r in runs.values())))
    print(f"seeds: {len(seeds)} ({seeds[0]}-{seeds[-1]}); runs: " + ", ".join(f"{n}={a.split('=', 1)[1]}" for n, a in zip(names, args)))
    for n in names:
        for sel in ("cv", "keep", "oracle"):  # checkpoint-independent selectors: must agree across runs
            base = [events(runs[names[0]][s][sel]) for s in seeds]
            if [events(runs[n][s][sel]) for s in seeds] != base:
                print(f"WARNING: {sel} differs between {names[0]} and {n}")
    print("run selector collisions ttc_violations sum per-seed(collisions+ttc) mean_regret")
    for n in names:
        for sel in SELECTORS:
            c = sum(int(runs[n][s][sel]["collisions"]) for s in seeds)
            t = sum(int(runs[n][s][sel]["ttc_violations"]) for s in seeds)
            ev = " ".join(str(events(runs[n][s][sel])) for s in seeds)
            dec = sum(runs[n][s][sel]["decisions"] for s in seeds)
            reg = sum(runs[n][s][sel]["regret"] * runs[n][s][sel]["decisions"] for s in seeds) / dec
            print(f"{n} {sel} {c} {t} {c + t} [{ev}] {reg:.4f}")
    arr = {(n, sel): np.array([events(runs[n][s][sel]) for s in seeds], float) for n in names for sel in SELECTORS}
    for n in names:
        compare(f"{n}: epg_mgcn - cv", arr[(n, "epg_mgcn")], arr[(n, "cv")])
        compare(f"{n}: epg_mgcn - keep", arr[(n, "epg_mgcn")], arr[(n, "keep")])
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            compare(f"epg_mgcn: {a} - {b}", arr[(a, "epg_mgcn")], arr[(b, "epg_mgcn")])
    print("state for state (added after the runs; module docstring):")
    for n, a in zip(names, args):
        states, disc = unsafe_states(Path(a.split("=", 1)[1]), "epg_mgcn", "cv")
        only_e = sum(d[3] == "epg_mgcn" for d in disc)
        p = sign_p(only_e, len(disc) - only_e)
        print(f"{n}: {states} states; epg_mgcn's choice unsafe where cv's is not: {only_e}, the reverse: "
              f"{len(disc) - only_e}; exact McNemar p = {p:.3f} (treats the states as independent; they are not)")
        for seed, t, group, who in disc:
            print(f"  seed {seed} t {t:.1f} s, state of {group}: only {who}'s choice unsafe")
        # consecutive decisions of one conflict are one event: count by seed instead
        by_seed: dict[int, int] = {}
        for seed, _, _, who in disc:
            by_seed[seed] = by_seed.get(seed, 0) + (1 if who == "epg_mgcn" else -1)
        worse, better, ps = sign_test(np.array(list(by_seed.values()), float))
        print(f"  by seed: epg_mgcn worse on {worse} seeds, better on {better}; sign test p = {ps:.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
