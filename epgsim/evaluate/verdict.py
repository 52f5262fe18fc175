"""Verdicts over seeds: rates with bootstrap confidence intervals, paired differences between
selectors, and the seeds a difference needs (pure functions of per-seed counts; numpy only).

The seed is the unit of resampling: a rate over seeds is the ratio of the sums (events over all
seeds / decisions or km over all seeds), and its interval resamples whole seeds with
replacement (`BOOTSTRAP_SAMPLES` times, from a fixed generator seed, so the same data give the
same interval), taking the 2.5 and 97.5 percentiles. A paired difference between two selectors
resamples the same seeds for both (their runs share each seed's traffic), which is what makes it
sharper than comparing two separate intervals.
"""

from __future__ import annotations

import numpy as np

BOOTSTRAP_SAMPLES = 4000
BOOTSTRAP_SEED = 0
Z_95 = 1.959964


def _resampled(n_seeds: int, samples: int, seed: int) -> np.ndarray:
    """(samples, n_seeds) seed indices drawn with replacement."""
    return np.random.default_rng(seed).integers(0, n_seeds, size=(samples, n_seeds))


def rate_ci(events: np.ndarray, exposure: np.ndarray, level: float = 0.95, samples: int = BOOTSTRAP_SAMPLES,
            seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """(rate, lo, hi): sum(events) / sum(exposure) over seeds ((S,) each) and its bootstrap
    interval. NaN for no exposure."""
    e, x = np.asarray(events, float), np.asarray(exposure, float)
    if x.sum() <= 0:
        return float("nan"), float("nan"), float("nan")
    idx = _resampled(e.size, samples, seed)
    den = x[idx].sum(axis=1)
    boot = np.where(den > 0, e[idx].sum(axis=1) / np.where(den > 0, den, 1.0), np.nan)
    lo, hi = np.nanpercentile(boot, [50 * (1 - level), 50 * (1 + level)])
    return float(e.sum() / x.sum()), float(lo), float(hi)


def paired_difference_ci(events_a: np.ndarray, exposure_a: np.ndarray, events_b: np.ndarray, exposure_b: np.ndarray,
                         level: float = 0.95, samples: int = BOOTSTRAP_SAMPLES,
                         seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """(rate_a - rate_b, lo, hi), both rates over the same resampled seeds."""
    ea, xa, eb, xb = (np.asarray(v, float) for v in (events_a, exposure_a, events_b, exposure_b))
    if xa.sum() <= 0 or xb.sum() <= 0:
        return float("nan"), float("nan"), float("nan")
    idx = _resampled(ea.size, samples, seed)
    da, db = xa[idx].sum(axis=1), xb[idx].sum(axis=1)
    ok = (da > 0) & (db > 0)
    boot = ea[idx].sum(axis=1)[ok] / da[ok] - eb[idx].sum(axis=1)[ok] / db[ok]
    lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)])
    return float(ea.sum() / xa.sum() - eb.sum() / xb.sum()), float(lo), float(hi)


def seeds_needed(per_seed_difference: np.ndarray, difference: float | None = None) -> float:
    """Seeds for a 95% interval of the mean per-seed difference to exclude 0 when the true
    difference is ``difference`` (default: the observed mean), from the per-seed spread:
    (1.96 sd / |difference|)^2, rounded up; inf when the difference is 0, NaN with under 2 seeds."""
    d = np.asarray(per_seed_difference, float)
    if d.size < 2:
        return float("nan")
    target = float(d.mean()) if difference is None else float(difference)
    if target == 0.0:
        return float("inf")
    return float(np.ceil((Z_95 * d.std(ddof=1) / abs(target)) ** 2))
