"""`epgsim eval`: predictors side by side on the same windows and metrics.

Which points count: every non-ego agent's valid future steps (the ego's future is its plan,
an input). Subsets reported for each model:

- ``all`` windows, and per category (car, truck, motorcycle), and the category-weighted ADE
  (the mean of the per-category ADEs of the categories present);
- ``planned``: windows whose ego follows a planned (not natural) future;
- ``planned_behind``: in those, the neighbours behind the ego (local x < 0 at the current
  frame; every neighbour is in the ego's or an adjacent lane by construction);
- ``plan_effect`` (when the windows hold decision groups, `epgsim.data.dataset.decision_groups`:
  a generated set's main-line window and its counterfactual branches): the offline plan-effect
  error, as the closed loop's (`epgsim.closedloop.report`) but against each group's first window instead
  of `keep` -- the predicted displacement of every neighbour between a branch and the
  reference, against the true one; ``error_m`` and ``true_m`` are means over the points, and
  ``share`` = error / true effect (1 for a predictor that ignores the plan, such as CV); for
  ``all`` neighbours and those ``behind`` the ego.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from epgsim.core import CATEGORY_NAMES, N_FUTURE, STEP_S
from epgsim.data.dataset import decision_groups, group_members
from epgsim.data.windows import WINDOW_KINDS, Window, stack_windows
from epgsim.evaluate import metrics as M

#: batch (stacked arrays) -> predictions (B, N, 25, 2) in the windows' local frame
BatchPredictor = Callable[[dict], np.ndarray]


def cv_predictor() -> BatchPredictor:
    from epgsim.predict.baselines import constant_velocity_kalman

    return lambda b: constant_velocity_kalman(b["history"], b["history_valid"])


def torch_predictor(model) -> BatchPredictor:
    """Each window's own ego future as its one plan (`TorchPredictor.predict_batch`), with the
    window's kind (``b["kind"]``: 1 planned, 0 natural) for a model that reads it."""
    from epgsim.predict.base import TorchPredictor

    p = TorchPredictor(model)
    return lambda b: p.predict_batch(b, b["ego_plan"][:, None], b.get("kind"))[:, 0]


def predict_all(predictors: dict[str, BatchPredictor], windows: list[Window], batch_size: int = 512):
    """Errors of every predictor: ({name: err (W, Nmax, 25)}, valid, category, behind, planned),
    rows in the order of ``windows``.

    The windows go to the predictors sorted by their number of agents, each batch padded to its
    own largest scene: a scene of 5 agents padded to the set's largest (14 to 20) costs a
    graph network 3-4x the rows and 10x the pairs, and padded agents change nothing for the
    real ones (tested), so only the speed depends on the order."""
    n_max = max(w.n_agents for w in windows)
    n_w, n_f = len(windows), windows[0].future.shape[1]
    errs: dict[str, np.ndarray] = {}  # allocated at the first batch, in each predictor's own dtype
    valid = np.zeros((n_w, n_max, n_f), bool)
    cat = None  # allocated at the first batch, in stack_windows' dtype
    behind = np.zeros((n_w, n_max), bool)
    planned = np.array([w.kind == "planned" for w in windows])
    order = np.argsort([w.n_agents for w in windows], kind="stable")
    for i in range(0, n_w, batch_size):
        idx = order[i:i + batch_size]
        chunk = [windows[j] for j in idx]
        b = stack_windows(chunk)  # padded to this batch's largest scene
        n = b["agent_mask"].shape[1]
        b["kind"] = np.array([WINDOW_KINDS.index(w.kind) for w in chunk])  # (B,) 0 natural, 1 planned
        v = b["future_valid"] & b["agent_mask"][..., None]
        v[:, 0] = False
        for name, p in predictors.items():
            e = M.displacement(p(b), b["future"])
            if name not in errs:
                errs[name] = np.zeros((n_w, n_max, n_f), e.dtype)
            errs[name][idx, :n] = e
        valid[idx, :n] = v
        if cat is None:
            cat = np.zeros((n_w, n_max), b["category"].dtype)
        cat[idx, :n] = b["category"]
        behind[idx, :n] = b["history"][:, :, -1, 0] < 0
    return errs, valid, cat, behind, planned


def evaluate(predictors: dict[str, BatchPredictor], windows: list[Window], batch_size: int = 512) -> dict:
    """The eval report (module docstring); JSON-ready."""
    if not windows:
        raise ValueError("no windows to evaluate")
    errs, valid, cat, behind, planned = predict_all(predictors, windows, batch_size)
    report: dict = {"windows": len(windows), "windows_planned": int(planned.sum()), "models": {}}
    for name, err in errs.items():
        r = M.summary(err, valid)
        r["per_category"] = {}
        cat_ades = []
        for c, cname in enumerate(CATEGORY_NAMES):
            vc = valid & (cat == c)[..., None]
            if vc.any():
                r["per_category"][cname] = M.summary(err, vc)
                cat_ades.append(r["per_category"][cname]["ade"])
        r["category_weighted_ade"] = float(np.mean(cat_ades))
        vp = valid & planned[:, None, None]
        r["planned"] = M.summary(err, vp)
        r["planned_behind"] = M.summary(err, vp & behind[..., None])
        r["error_by_step"] = M.error_by_step(err, valid).tolist()
        report["models"][name] = r
    groups = decision_groups(windows)
    if groups:
        effect = plan_effect(predictors, windows, groups)
        report["decision_groups"] = len(groups)
        for name, r in effect.items():
            report["models"][name]["plan_effect"] = r
    return report


def plan_effect(predictors: dict[str, BatchPredictor], windows: list[Window], groups: list[list[int]],
                groups_per_batch: int = 64) -> dict:
    """{name: {"all": {...}, "behind": {...}}} with ``error_m``, ``true_m``, ``share`` and
    ``points`` each: the plan-effect error over ``groups`` (module docstring)."""
    sums = {k: {"all": np.zeros(3), "behind": np.zeros(3)} for k in predictors}  # error, true, points
    for g0 in range(0, len(groups), groups_per_batch):
        members, ref = group_members(windows, groups[g0:g0 + groups_per_batch])
        ref = np.asarray(ref)
        b = stack_windows(members)
        b["kind"] = np.array([WINDOW_KINDS.index(w.kind) for w in members])
        m = M.plan_effect_mask(b["future_valid"], b["agent_mask"], ref)
        behind = m & (b["history"][:, :, -1, 0] < 0)[..., None]
        for name, p in predictors.items():
            err, true = M.plan_effect_error(p(b), b["future"], ref)
            for part, mm in (("all", m), ("behind", behind)):
                sums[name][part] += (err[mm].sum(), true[mm].sum(), mm.sum())
    out = {}
    for name, parts in sums.items():
        out[name] = {part: {"error_m": float(e / max(n, 1)), "true_m": float(t / max(n, 1)),
                            "share": float(e / t) if t > 0 else float("nan"), "points": int(n)}
                     for part, (e, t, n) in parts.items()}
    return out


def plot_error_vs_horizon(report: dict, path, title: str = "") -> None:
    from epgsim.plots import plt, save_figure

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    t = np.arange(1, N_FUTURE + 1) * STEP_S
    for name, r in report["models"].items():
        ax[0].plot(t, r["error_by_step"], label=name)
        ks = sorted(r["rmse_s"], key=int)
        ax[1].plot([int(k) for k in ks], [r["rmse_s"][k] for k in ks], "o-", label=name)
    ax[0].set_xlabel("horizon [s]")
    ax[0].set_ylabel("mean displacement [m]")
    ax[1].set_xlabel("horizon [s]")
    ax[1].set_ylabel("RMSE [m]")
    ax[0].legend()
    ax[0].grid(alpha=0.3)
    ax[1].grid(alpha=0.3)
    fig.suptitle(title or f"error versus horizon ({report['windows']} windows)")
    fig.tight_layout()
    save_figure(fig, path)


def format_table(report: dict) -> str:
    lines = [f"{'model':<12}{'ADE':>8}" + "".join(f"{'FDE' + k + 's':>8}" for k in "12345")
             + "".join(f"{'RMSE' + k + 's':>9}" for k in "15") + f"{'catADE':>8}{'plan ADE':>10}{'behind':>8}"]
    for name, r in report["models"].items():
        lines.append(f"{name:<12}{r['ade']:>8.3f}" + "".join(f"{r['fde_s'][k]:>8.3f}" for k in "12345")
                     + "".join(f"{r['rmse_s'][k]:>9.3f}" for k in "15")
                     + f"{r['category_weighted_ade']:>8.3f}{r['planned']['ade']:>10.3f}{r['planned_behind']['ade']:>8.3f}")
    lines.append(f"{report['windows']} windows ({report['windows_planned']} planned)")
    if "decision_groups" in report:
        lines.append(f"plan-effect error / true effect over {report['decision_groups']} decisions "
                     f"(branch against main line), all neighbours | behind the ego:")
        for name, r in report["models"].items():
            pe = r["plan_effect"]
            lines.append(f"  {name:<12}{pe['all']['share']:>7.3f} ({pe['all']['error_m']:.3f} of {pe['all']['true_m']:.3f} m)"
                         f"{pe['behind']['share']:>9.3f} ({pe['behind']['error_m']:.3f} of {pe['behind']['true_m']:.3f} m)")
    return "\n".join(lines)
