"""The figures of a closed-loop run (`epgsim run`, `epgsim compare`), from recorded decisions only.

``what_if.png`` (one decision, one panel per plan), ``error_vs_horizon.png`` and
``safety_timeline.png``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from epgsim.closedloop.loop import RunResult
from epgsim.closedloop.step import Decision
from epgsim.core import STEP_S
from epgsim.evaluate.safety import TTC_THRESHOLD_S


def what_if_figure(d: Decision, path: Path, predictor: str = "epg_mgcn") -> None:
    from epgsim.plots import plt, save_figure

    K = len(d.plan_names)
    cols = min(K, 3)
    rows = (K + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.2 * rows), squeeze=False)
    w = d.window
    pred_name = predictor if predictor in d.predicted else next(iter(d.predicted))
    for k, ax in enumerate(axes.flat):
        if k >= K:
            ax.axis("off")
            continue
        for j in range(w.n_agents):
            hv = w.history_valid[j]
            ax.plot(w.history[j, hv, 0], w.history[j, hv, 1], color="0.6", lw=1.2)
            if j == 0:
                continue
            tv = d.true_valid[k, j]
            ax.plot(d.true[k, j, tv, 0], d.true[k, j, tv, 1], color="tab:green", lw=1.5, label="true" if j == 1 else None)
            ax.plot(d.predicted[pred_name][k, j, :, 0], d.predicted[pred_name][k, j, :, 1], "--", color="tab:orange",
                    lw=1.5, label=pred_name if j == 1 else None)
            if "cv" in d.predicted and pred_name != "cv":
                ax.plot(d.predicted["cv"][k, j, :, 0], d.predicted["cv"][k, j, :, 1], ":", color="tab:purple",
                        lw=1.0, label="cv" if j == 1 else None)
        ax.plot(d.plans_local[k, :, 0], d.plans_local[k, :, 1], color="tab:blue", lw=2.2, label="ego plan")
        ax.plot([0], [0], "s", color="tab:blue")
        ax.set_title(f"{d.plan_names[k]}  (true score {d.scores['true'][k]:.2f})", fontsize=9)
        ax.set_xlabel("x along the road [m]")
        ax.set_ylabel("y [m]")
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"what-if at t = {d.t_s:.1f} s: history (grey), ego plan, true and predicted neighbours")
    fig.tight_layout()
    save_figure(fig, path)


def error_horizon_figure(decisions: list[Decision], path: Path) -> None:
    from epgsim.plots import plt, save_figure

    fig, ax = plt.subplots(figsize=(6, 4))
    t = np.arange(1, 26) * STEP_S
    for name in decisions[0].predicted:
        s, n = np.zeros(25), np.zeros(25)
        for d in decisions:
            v = d.true_valid.copy()
            v[:, 0] = False
            e = np.linalg.norm(d.predicted[name] - d.true, axis=-1)
            s += np.where(v, e, 0).sum(axis=(0, 1))
            n += v.sum(axis=(0, 1))
        ax.plot(t, s / np.maximum(n, 1), label=name)
    ax.set_xlabel("horizon [s]")
    ax.set_ylabel("counterfactual displacement error [m]")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def safety_timeline_figure(result: RunResult, path: Path) -> None:
    from epgsim.plots import plt, save_figure

    fig, ax = plt.subplots(figsize=(8, 3.8))
    for sel in result.chosen:
        ts, ttc = [], []
        for d in result.decisions:
            if sel in d.selectors:
                k = d.plan_names.index(d.chosen[sel])
                ts.append(d.t_s)
                ttc.append(min(d.safety["true"][k].min_ttc_s, 10.0))
        ax.plot(ts, ttc, ".-", label=sel)
    ax.axhline(TTC_THRESHOLD_S, color="r", lw=1, ls="--", label=f"TTC bound {TTC_THRESHOLD_S} s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("true min TTC of the chosen plan [s] (capped at 10)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
