"""Reports of a closed-loop run, from recorded decisions and trajectories only.

summary.json keys: ``selectors.<name>.{collisions, ttc_violations, ttc_violations_avoidable
(at decisions where some plan's true branch was safe), min_gap_m, progress_m,
comfort, regret, regret_score, decisions}``; ``regret_all_states.{decisions, <selector>.{differs,
regret, regret_score}}`` (`regret_all_states`: every selector judged at every recorded state);
``counterfactual.<predictor>.{ade, fde,
plan_effect_error, plan_effect_error_behind, true_plan_effect, true_plan_effect_behind,
ade_by_category, fde_by_category, plan_effect_by_category, by_plan}`` (`counterfactual_errors`);
``ego_path_max_deviation_m``; ``warnings`` (`predictor_warnings`: a predictor whose counterfactual
ADE is worse than constant velocity's).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from epgsim.atomic import write_text
from epgsim.closedloop.loop import RunResult
from epgsim.closedloop.step import Decision, choose
from epgsim.core import CATEGORY_NAMES, STEP_S, Scene
from epgsim.data.tracks import Tracks
from epgsim.evaluate import safety as S


def chosen_violation(true_safety: list[S.PlanSafety], k: int) -> tuple[bool, bool]:
    """(whether plan ``k``'s true branch violates the TTC bound, whether that was avoidable: some
    plan's true branch at the same decision has neither a TTC violation nor a collision).
    ``true_safety``: one `PlanSafety` per plan, on the true futures."""
    violated = S.ttc_violation(true_safety[k].min_ttc_s)
    safe_exists = any(not S.ttc_violation(r.min_ttc_s) and not r.collided for r in true_safety)
    return violated, violated and safe_exists


@dataclass(frozen=True)
class SelectorOutcome:
    """One selector's closed loop (`selector_outcomes`): collisions of its ego (one per other
    vehicle touched), TTC violations of its chosen plans' true branches and how many of them
    some plan avoided, the smallest bumper gap [m] and progress [m] of its main line, the main
    line's comfort (`safety.comfort`), its regret against the oracle (the share of its
    decisions where it chose otherwise) and the true score lost, and its number of decisions."""

    collisions: int
    ttc_violations: int
    ttc_violations_avoidable: int
    min_gap_m: float
    progress_m: float
    comfort: dict
    regret: float
    regret_score: float
    decisions: int

    def to_dict(self) -> dict:
        """JSON-ready, the fields in their order (``comfort`` copied)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["comfort"] = dict(self.comfort)
        return out


def selector_outcomes(result: RunResult) -> dict[str, SelectorOutcome]:
    """Every selector's `SelectorOutcome`, from its main line and its decisions."""
    out = {}
    for sel, scenes in result.trajectories.items():
        tk = Tracks.from_scenes(scenes, STEP_S)
        e = int(np.flatnonzero(tk.ids == tk.ego_id)[0])
        ego_xy = tk.xy[:, e]
        others = [c for c in range(tk.n_vehicles) if c != e]
        # one per other vehicle the ego touched, however many steps and in whichever order the
        # backend names the pair
        pairs = {tuple(sorted(p)) for s in scenes for p in s.collisions.tolist() if s.ego_id in p}
        mine = [d for d in result.decisions if sel in d.selectors]
        ttc_v, avoidable, lost, differs = 0, 0, [], 0
        for d in mine:
            k = d.plan_names.index(d.chosen[sel])
            violated, could_avoid = chosen_violation(d.safety["true"], k)
            ttc_v += int(violated)
            avoidable += int(could_avoid)
            other, loss = _lost(d, sel)
            differs += int(other)
            lost.append(loss)
        gap = S.min_gap(ego_xy, tk.size[e], np.swapaxes(tk.xy[:, others], 0, 1), tk.size[others], tk.valid[:, others].T)
        out[sel] = SelectorOutcome(
            collisions=len(pairs),
            ttc_violations=ttc_v,
            ttc_violations_avoidable=avoidable,
            min_gap_m=float(gap),
            progress_m=float(ego_xy[-1, 0] - ego_xy[0, 0]),
            comfort=S.comfort(ego_xy, STEP_S),
            regret=differs / max(len(mine), 1),
            regret_score=float(np.mean(lost)) if lost else 0.0,
            decisions=len(mine),
        )
    return out


def counterfactual_errors(decisions: list[Decision]) -> dict:
    """Per predictor, over the neighbours (agent 0, the ego, is its plan) of every plan of every
    decision: the counterfactual error, predicted against true futures (``ade``, ``fde`` [m]),
    and the plan-effect error, |(predicted k - predicted keep) - (true k - true keep)| [m] at
    every step where both futures are valid, with the true effect |true k - true keep| beside
    it; "behind": neighbours with local x < 0 at the decision.

    Keys: ``ade, fde, plan_effect_error, true_plan_effect, plan_effect_error_behind,
    true_plan_effect_behind``; ``ade_by_category.<cat>``, ``fde_by_category.<cat>``;
    ``plan_effect_by_category.<cat>.{error, true_effect, error_behind, true_effect_behind}``;
    ``by_plan.<plan>.{ade, fde}`` and, for plans other than ``keep``, the four plan-effect keys.
    Means are over the points (neighbour steps) they pool. A category without points is left
    out of its dict; a plan of the decisions is always in ``by_plan``, NaN where it has no points
    (as the overall keys are)."""
    names = list(decisions[0].predicted) if decisions else []
    return {name: _counterfactual_errors_of(decisions, name) for name in names}


#: the plan-effect keys' names inside ``plan_effect_by_category.<cat>``
_CATEGORY_KEYS = {"plan_effect_error": "error", "true_plan_effect": "true_effect",
                  "plan_effect_error_behind": "error_behind", "true_plan_effect_behind": "true_effect_behind"}


def _counterfactual_errors_of(decisions: list[Decision], name: str) -> dict:
    # flat arrays, one entry per point, with the point's plan, category and side as tags
    ade: dict[str, list] = {"e": [], "plan": [], "cat": []}
    fde: dict[str, list] = {"e": [], "plan": [], "cat": []}
    eff: dict[str, list] = {"e": [], "true": [], "plan": [], "cat": [], "behind": []}
    for d in decisions:
        v = d.true_valid.copy()
        v[:, 0] = False
        pred = d.predicted[name]
        err = np.linalg.norm(pred - d.true, axis=-1)  # (K, N, F)
        cat = np.broadcast_to(d.window.category[None, :, None].astype(int), v.shape)
        plan = np.broadcast_to(np.array(d.plan_names, dtype=object)[:, None, None], v.shape)
        last = v[..., -1]
        for part, m, sl in ((ade, v, np.s_[...]), (fde, last, np.s_[..., -1])):
            part["e"].append(err[sl][m])
            part["cat"].append(cat[sl][m])
            part["plan"].append(plan[sl][m])
        kk = d.plan_names.index("keep")
        behind = d.window.history[:, -1, 0] < 0
        for k in range(len(d.plan_names)):
            if k == kk:
                continue
            both = v[k] & v[kk]
            dt = d.true[k] - d.true[kk]
            eff["e"].append(np.linalg.norm(pred[k] - pred[kk] - dt, axis=-1)[both])
            eff["true"].append(np.linalg.norm(dt, axis=-1)[both])
            eff["cat"].append(cat[k][both])
            eff["plan"].append(plan[k][both])
            eff["behind"].append(np.broadcast_to(behind[:, None], both.shape)[both])
    flat = lambda part: {k: np.concatenate(x) if x else np.zeros(0) for k, x in part.items()}  # noqa: E731
    ade, fde, eff = flat(ade), flat(fde), flat(eff)
    mean = lambda x, m=None: float(x[m].mean()) if (x.size if m is None else m.any()) else float("nan")  # noqa: E731

    def effect(m):
        mb = m & eff["behind"].astype(bool)
        return {"plan_effect_error": mean(eff["e"], m), "true_plan_effect": mean(eff["true"], m),
                "plan_effect_error_behind": mean(eff["e"], mb), "true_plan_effect_behind": mean(eff["true"], mb)}

    every = np.ones(eff["e"].shape, bool)
    out = {"ade": mean(ade["e"]), "fde": mean(fde["e"]), **effect(every)}
    present = sorted(set(ade["cat"].tolist()))
    out["ade_by_category"] = {CATEGORY_NAMES[c]: mean(ade["e"], ade["cat"] == c) for c in present}
    out["fde_by_category"] = {CATEGORY_NAMES[c]: mean(fde["e"], fde["cat"] == c) for c in present if (fde["cat"] == c).any()}
    out["plan_effect_by_category"] = {
        CATEGORY_NAMES[c]: {_CATEGORY_KEYS[k]: x for k, x in effect(eff["cat"] == c).items()}
        for c in present if (eff["cat"] == c).any()}
    plans = list(dict.fromkeys(p for d in decisions for p in d.plan_names))
    out["by_plan"] = {}
    for p in plans:
        row = {"ade": mean(ade["e"], ade["plan"] == p), "fde": mean(fde["e"], fde["plan"] == p)}
        if p != "keep":
            row.update(effect(eff["plan"] == p))
        out["by_plan"][p] = row
    return out


#: the selectors compared at every recorded state (`regret_all_states`)
ALL_STATES = ("epg_mgcn", "cv", "keep")


def _lost(d: Decision, sel: str) -> tuple[bool, float]:
    """(whether selector ``sel``'s choice at ``d`` differs from the oracle's, the true score
    lost). The choice is `choose`'s, so it is defined at every decision, also at those of other
    groups (every predictor scores every decision); where ``sel`` took part it is its own."""
    best, mine = choose(d, "oracle"), choose(d, sel)
    return best != mine, float(d.scores["true"][d.plan_names.index(best)] - d.scores["true"][d.plan_names.index(mine)])


def regret_all_states(decisions: list[Decision], selectors: tuple[str, ...] = ALL_STATES) -> dict:
    """Regret at the same states for every selector: over ALL decisions of the run (every
    group's; a state any selector reached), how often each selector's choice there would differ
    from the oracle's (``differs``; ``regret`` = differs / decisions) and the true score it would
    lose on average (``regret_score``). The per-selector regret of `selector_outcomes` is over
    each selector's own states, which differ once the selectors have chosen differently (their
    groups split and never meet again); this one compares them state for state. Selectors
    without their predictor's scores in the decisions are left out."""
    usable = [s for s in selectors if s == "keep" or all(s in d.scores for d in decisions)]
    out: dict = {"decisions": len(decisions)}
    for sel in usable:
        res = [_lost(d, sel) for d in decisions]
        differs = sum(x for x, _ in res)
        out[sel] = {"differs": differs, "regret": differs / max(len(res), 1),
                    "regret_score": float(np.mean([y for _, y in res])) if res else 0.0}
    return out


def _behind(d: Decision, same_lane: bool) -> bool:
    """Whether the window of ``d`` has a neighbour behind the ego now (in the ego's lane)."""
    w = d.window
    m = w.history_valid[1:, -1] & (w.history[1:, -1, 0] < 0)
    if same_lane:
        m &= w.lane[1:] == w.lane[0]
    return bool(m.any())


def typical_decision(decisions: list[Decision]) -> Decision:
    """The decision of the first group nearest the middle of the run, among those with a
    follower in the ego's lane (the neighbour that reacts most to the ego's plans), else with
    a neighbour behind in any lane, else all of them."""
    first = [d for d in decisions if "epg_mgcn" in d.selectors or d.selectors == decisions[0].selectors]
    pool = [d for d in first if _behind(d, True)] or [d for d in first if _behind(d, False)] or first
    return pool[len(pool) // 2]


def summary(result: RunResult, scenario_name: str, seed: int, wall_s: float) -> dict:
    decisions = result.decisions
    out = {
        "scenario": scenario_name, "seed": seed, "wall_s": round(wall_s, 2),
        "decisions": len(decisions),
        "selectors": {sel: o.to_dict() for sel, o in selector_outcomes(result).items()},
        # every predictor of the run, the ``--predictor`` ones too, judged at every state
        "regret_all_states": regret_all_states(
            decisions, tuple(dict.fromkeys((*ALL_STATES, *(decisions[0].predicted if decisions else ()))))),
        "counterfactual": counterfactual_errors(decisions),
        "ego_path_max_deviation_m": max((d.ego_path_deviation_m for d in decisions), default=0.0),
    }
    out["warnings"] = predictor_warnings(out["counterfactual"])
    return out


#: the predictor every other one is held against (`predictor_warnings`)
REFERENCE_PREDICTOR = "cv"


def predictor_warnings(counterfactual: dict, reference: str = REFERENCE_PREDICTOR) -> list[dict]:
    """One entry per predictor whose counterfactual ADE (``counterfactual.<name>.ade`` [m], as
    `counterfactual_errors` or `aggregate_summaries` give it) is worse than ``reference``'s
    (constant velocity): ``{"kind": "ade_worse_than_cv", "predictor", "ade_m", "cv_ade_m",
    "ratio", "advice"}``, in the dict's order. A predictor that cannot beat constant velocity
    on this road is most likely trained on other traffic; NaN ADEs (no points) give nothing."""
    ref = counterfactual.get(reference, {}).get("ade", float("nan"))
    if not (ref == ref and 0.0 < ref < float("inf")):
        return []
    out = []
    for name, c in counterfactual.items():
        ade = c.get("ade", float("nan"))
        if name == reference or not (ade == ade and ade > ref):
            continue
        where = "predictor.checkpoint" if name == "epg_mgcn" else f"--predictor {name}"
        out.append({"kind": "ade_worse_than_cv", "predictor": name, "ade_m": ade, "cv_ade_m": ref,
                    "ratio": ade / ref,
                    "advice": f"its checkpoint does not fit this road's traffic: generate data for this scenario "
                              f"and train on it (epgsim generate FILE --out DATA, then epgsim train --data DATA "
                              f"--out CKPT, and set {where} to CKPT), or use another checkpoint ({where}; the shipped "
                              f"`family` was trained on many roads)"})
    return out


def warning_lines(warnings: list[dict]) -> list[str]:
    """`predictor_warnings` as terminal lines."""
    return [f"warning: {w['predictor']}'s counterfactual ADE {w['ade_m']:.2f} m is worse than constant velocity's "
            f"{w['cv_ade_m']:.2f} m (x{w['ratio']:.2f}): {w['advice']}" for w in warnings]


def aggregate_summaries(summaries: list[dict]) -> dict:
    """Selector outcomes over several runs (`summary` dicts, e.g. one per seed): per selector the
    sums of collisions, TTC violations and decisions, regret and score lost averaged over all
    decisions (weighted by each run's decision count), mean progress per run, smallest gap;
    `regret_all_states` over all runs (counts summed, score lost weighted by decisions);
    and per run, each selector's TTC violations and collisions side by side (the paired view:
    the same seed is the same traffic); ``warnings``: `predictor_warnings` on the runs' mean ADEs."""
    if not summaries:
        raise ValueError("no runs to aggregate")
    out: dict = {"runs": len(summaries), "seeds": [s["seed"] for s in summaries], "selectors": {}, "per_run": []}
    for sel in summaries[0]["selectors"]:
        rows = [s["selectors"][sel] for s in summaries]
        n = sum(r["decisions"] for r in rows)
        out["selectors"][sel] = {
            "collisions": sum(r["collisions"] for r in rows),
            "ttc_violations": sum(r["ttc_violations"] for r in rows),
            "ttc_violations_avoidable": sum(r["ttc_violations_avoidable"] for r in rows),
            "decisions": n,
            "regret": sum(r["regret"] * r["decisions"] for r in rows) / max(n, 1),
            "regret_score": sum(r["regret_score"] * r["decisions"] for r in rows) / max(n, 1),
            "progress_m": sum(r["progress_m"] for r in rows) / len(rows),
            "min_gap_m": min(r["min_gap_m"] for r in rows),
        }
    with_all = [s["regret_all_states"] for s in summaries if "regret_all_states" in s]
    if with_all:
        n = sum(r["decisions"] for r in with_all)
        agg: dict = {"decisions": n}
        for sel in (k for k in with_all[0] if k != "decisions"):
            differs = sum(r[sel]["differs"] for r in with_all)
            agg[sel] = {"differs": differs, "regret": differs / max(n, 1),
                        "regret_score": sum(r[sel]["regret_score"] * r["decisions"] for r in with_all) / max(n, 1)}
        out["regret_all_states"] = agg
    with_cf = [s["counterfactual"] for s in summaries if "counterfactual" in s]
    if len(with_cf) == len(summaries):
        # per predictor: the runs' mean ADE and FDE, and the plan-effect shares as the sum over
        # the runs of each run's mean error over the sum of its mean true effect
        out["counterfactual"] = {p: {
            "ade": float(np.mean([c[p]["ade"] for c in with_cf])),
            "fde": float(np.mean([c[p]["fde"] for c in with_cf])),
            "plan_effect_share": _share(with_cf, p, ""),
            "plan_effect_share_behind": _share(with_cf, p, "_behind"),
            # the same shares per category and per plan, over the runs that have them
            "plan_effect_share_by_category": _shares_of(
                [c[p].get("plan_effect_by_category", {}) for c in with_cf], "error", "true_effect"),
            "plan_effect_share_by_plan": _shares_of(
                [c[p].get("by_plan", {}) for c in with_cf], "plan_effect_error", "true_plan_effect"),
        } for p in with_cf[0]}
        out["warnings"] = predictor_warnings(out["counterfactual"])
    for s in summaries:
        out["per_run"].append({"seed": s["seed"], **{sel: {"ttc_violations": o["ttc_violations"],
                                                            "ttc_violations_avoidable": o["ttc_violations_avoidable"],
                                                            "collisions": o["collisions"]}
                                                      for sel, o in s["selectors"].items()}})
    return out


def _share(runs: list[dict], predictor: str, part: str) -> float:
    """Sum over the runs of each run's mean plan-effect error over the sum of its mean true
    effect; runs where it is NaN (no such neighbour in the run) are left out, as in `_shares_of`."""
    pairs = [(r[predictor][f"plan_effect_error{part}"], r[predictor][f"true_plan_effect{part}"]) for r in runs]
    pairs = [(e, t) for e, t in pairs if t == t]
    true = sum(t for _, t in pairs)
    return sum(e for e, _ in pairs) / true if true > 0 else float("nan")


def _shares_of(runs: list[dict], err_key: str, true_key: str) -> dict:
    """``{part: {"all": share, "behind": share}}`` for each part (a category, a plan) of the runs'
    dicts, as `_share`: the runs' mean errors summed over their mean true effects summed, runs
    without that part or with NaN means left out."""
    out = {}
    for part in dict.fromkeys(k for r in runs for k in r):
        rows = [r[part] for r in runs if part in r and err_key in r[part]]
        shares = {}
        for side, sfx in (("all", ""), ("behind", "_behind")):
            pairs = [(r[err_key + sfx], r[true_key + sfx]) for r in rows if r[true_key + sfx] == r[true_key + sfx]]
            true = sum(t for _, t in pairs)
            shares[side] = sum(e for e, _ in pairs) / true if true > 0 else float("nan")
        if rows:
            out[part] = shares
    return out


def counterfactual_table(cf: dict) -> str:
    """`aggregate_summaries`' counterfactual errors, one row per predictor."""
    lines = [f"{'predictor':<12}{'ADE m':>8}{'FDE m':>8}{'plan-effect error / effect':>28}{'behind the ego':>16}"]
    for p, c in cf.items():
        lines.append(f"{p:<12}{c['ade']:>8.3f}{c['fde']:>8.3f}{c['plan_effect_share']:>28.3f}"
                     f"{c['plan_effect_share_behind']:>16.3f}")
    return "\n".join(lines)


def counterfactual_by_plan_table(cf: dict) -> str:
    """One run's `counterfactual_errors` per plan: each predictor's ADE [m], and its plan-effect
    error over the true effect behind the ego (a ratio; ``ref`` for keep, the reference; ``-``
    where no neighbour behind had a true effect)."""
    preds = list(cf)
    plans = list(dict.fromkeys(p for c in cf.values() for p in c.get("by_plan", {})))
    lines = [f"{'plan':<18}" + "".join(f"{p + ' ADE m':>16}{'effect err./effect, behind':>28}" for p in preds)]
    for plan in plans:
        cells = []
        for p in preds:
            r = cf[p].get("by_plan", {}).get(plan, {})
            t = r.get("true_plan_effect_behind", float("nan"))
            share = r["plan_effect_error_behind"] / t if t == t and t > 0 else float("nan")
            text = "ref" if plan == "keep" else (f"{share:.2f}" if share == share else "-")
            cells.append(f"{r.get('ade', float('nan')):>16.2f}{text:>28}")
        lines.append(f"{plan:<18}" + "".join(cells))
    return "\n".join(lines)


def write_decisions_csv(decisions: list[Decision], path: Path) -> None:
    buf = io.StringIO()
    preds = list(decisions[0].predicted) if decisions else []
    w = csv.writer(buf)
    w.writerow(["t_s", "selectors", "plan", "chosen_by", "leaves_road", "breaks_comfort", "true_score",
                *[f"{p}_score" for p in preds], "true_collision", "true_at_fault_collision", "true_min_ttc_s", "true_min_gap_m",
                "true_max_follower_decel_mps2", "progress_m", *[f"{p}_ade_m" for p in preds]])
    for d in decisions:
        for k, name in enumerate(d.plan_names):
            t = d.safety["true"][k]
            ades = [f"{a:.3f}" if a == a else "" for a in plan_ades(d, k).values()]
            w.writerow([f"{d.t_s:.1f}", "|".join(d.selectors), name,
                        "|".join(s for s, c in d.chosen.items() if c == name), int(d.plan_flags[k].leaves_road),
                        int(d.plan_flags[k].breaks_comfort), f"{d.scores['true'][k]:.4f}",
                        *[f"{d.scores[p][k]:.4f}" for p in preds], int(t.collided or d.true_collision_event[k]),
                        int(t.at_fault_collision),
                        f"{t.min_ttc_s:.3f}", f"{t.min_gap_m:.3f}", f"{t.max_follower_decel_mps2:.3f}",
                        f"{t.progress_m:.2f}", *ades])
    write_text(path, buf.getvalue())


def plan_ades(d: Decision, k: int) -> dict[str, float]:
    """Per predictor: ADE [m] of the neighbours under plan k (NaN when none has a true future)."""
    v = d.true_valid[k].copy()
    v[0] = False
    out = {}
    for p, pred in d.predicted.items():
        e = np.linalg.norm(pred[k] - d.true[k], axis=-1)[v]
        out[p] = float(e.mean()) if e.size else float("nan")
    return out


def plans_table(d: Decision) -> str:
    preds = list(d.predicted)
    head = (f"{'plan':<18}" + "".join(f"{p + ' score':>16}" for p in preds)
            + f"{'true score':>12}{'collision':>10}{'min TTC s':>10}{'min gap m':>10}" + "".join(f"{p + ' ADE':>13}" for p in preds))
    lines = [f"what-if at t = {d.t_s:.1f} s ({d.window.n_agents - 1} neighbours)", head]
    for k, name in enumerate(d.plan_names):
        t = d.safety["true"][k]
        ades = [f"{a:>13.2f}" if a == a else f"{'-':>13}" for a in plan_ades(d, k).values()]
        coll = ("yes" if t.at_fault_collision else "hit") if (t.collided or d.true_collision_event[k]) else "no"
        ttc = t.min_ttc_s
        lines.append(f"{name:<18}" + "".join(f"{d.scores[p][k]:>16.3f}" for p in preds) + f"{d.scores['true'][k]:>12.3f}"
                     f"{coll:>10}{ttc if np.isfinite(ttc) else float('inf'):>10.2f}{t.min_gap_m:>10.2f}" + "".join(ades))
    return "\n".join(lines)


def regret_all_states_table(r: dict) -> str:
    """`regret_all_states` (or its aggregate) in one line."""
    parts = [f"{sel} {v['differs']} ({v['regret']:.2f}, score lost {v['regret_score']:.4f})"
             for sel, v in r.items() if sel != "decisions"]
    return f"at all {r['decisions']} states, choices differing from the oracle's: " + ", ".join(parts)


def selectors_table(outcomes: dict) -> str:
    lines = [f"{'selector':<10}{'collisions':>11}{'TTC viol.':>10}{'avoidable':>10}{'min gap m':>10}{'progress m':>11}"
             f"{'regret':>8}{'score lost':>11}"]
    for s, o in outcomes.items():
        lines.append(f"{s:<10}{o['collisions']:>11}{o['ttc_violations']:>10}{o['ttc_violations_avoidable']:>10}"
                     f"{o['min_gap_m']:>10.2f}{o['progress_m']:>11.1f}"
                     f"{o['regret']:>8.2f}{o['regret_score']:>11.3f}")
    return "\n".join(lines)


def past_road_end(scenes: list[Scene], road_length_m: float) -> float | None:
    """The first time [s] at which the ego's centre is beyond ``road_length_m`` along the road
    (`safety.first_time_beyond`), or None."""
    return S.first_time_beyond([sc.xy[sc.ego_index, 0] for sc in scenes], [sc.t for sc in scenes], road_length_m)


def road_end_warning(late: dict[str, float | None], road_length_m: float) -> str | None:
    """One line for the terminal when an ego (per selector: the time it passed the road's end,
    or None) drove past the road's end, or None."""
    late = {sel: t for sel, t in late.items() if t is not None}
    if not late:
        return None
    first = min(late, key=late.get)
    return (f"warning: the ego drove past the road's end ({road_length_m:g} m) at t = {late[first]:.1f} s "
            f"({', '.join(sorted(late))}): what follows is off the road; start the ego earlier "
            f"(ego.start_x_m) or shorten duration_s")
