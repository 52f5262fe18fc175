"""``report.html``: one page per output folder of `epgsim run`, `epgsim seeds` or `epgsim compare`.

Built from the folder's files alone (summary.json, decisions.csv, selectors.json, plans.csv,
scenario.json, figures.json and the figures), so `epgsim report DIR` rebuilds it at any time.
The page is self-contained: inline style, no script, no server and nothing from the network;
its images and videos are files of the folder, referenced by relative paths, and only those
that exist. Numbers are rounded as the terminal tables round them
(`epgsim.closedloop.report`).
"""

from __future__ import annotations

import csv
import json
import math
from html import escape
from pathlib import Path

from epgsim.atomic import json_safe, write_text
from epgsim.errors import UserError

REPORT = "report.html"
SCENARIO_FILE = "scenario.json"
#: written beside the figures by `epgsim.closedloop.figures.run_figures`: which decision each shows
FIGURE_INDEX = "figures.json"

_STYLE = """body{font-family:sans-serif;max-width:1500px;margin:1em auto;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #ccc;padding:2px 8px}
td.n{text-align:right;font-variant-numeric:tabular-nums}th{background:#f0f0f0}tr.bad td{background:#fde0dc}
figure{margin:1em 0}figure img,figure video{max-width:100%;border:1px solid #ddd}figcaption{font-size:.9em;color:#444}
.warn{color:#a00}.dim{color:#666}"""


def write_report(folder: str | Path, scenario=None) -> Path:
    """Write ``folder/report.html`` for the outputs in ``folder`` (a run's, a seed set's or a
    compare's) and return its path; with ``scenario`` (a `Scenario`) also ``scenario.json``,
    which the page shows. `UserError` when the folder holds none of those outputs."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: no such folder")
    if scenario is not None:
        write_text(folder / SCENARIO_FILE, json.dumps(json_safe(scenario.model_dump(mode="json")), indent=2,
                                                      sort_keys=True) + "\n")
    if (folder / "selectors.json").is_file():
        body = _seeds_body(folder)
    elif (folder / "summary.json").is_file():
        body = _run_body(folder)
    elif (folder / "plans.csv").is_file():
        body = _compare_body(folder)
    else:
        raise UserError(f"{folder}: no summary.json, selectors.json or plans.csv: not an output folder of "
                        "epgsim run, seeds or compare")
    title, sections = body
    page = (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{escape(title)}</title>"
            f"<style>{_STYLE}</style></head><body>\n<h1>{escape(title)}</h1>\n" + "\n".join(sections) + "\n</body></html>\n")
    return write_text(folder / REPORT, page)


def _load_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise UserError(f"{path}: not readable JSON ({e})") from None


def _rows(path: Path) -> list[dict]:
    try:
        with path.open(newline="") as f:
            return list(csv.DictReader(f))
    except (OSError, csv.Error) as e:
        raise UserError(f"{path}: not a readable CSV ({e})") from None


def _num(v, fmt: str) -> str:
    """``v`` formatted like the terminal; ``-`` for a missing or NaN value, ``inf`` for null
    times to collision (JSON writes infinity as null)."""
    if v is None or v == "":
        return "-"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return escape(str(v))
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf"
    return format(round(x), fmt) if fmt == "d" else format(x, fmt)


def _table(head: list[str], rows: list[list[str]], cls: str, bad: list[bool] | None = None) -> str:
    """An HTML table; cells are already escaped or formatted; numbers right-aligned."""
    out = [f'<table class="{cls}"><tr>' + "".join(f"<th>{escape(h)}</th>" for h in head) + "</tr>"]
    for i, r in enumerate(rows):
        mark = ' class="bad"' if bad and bad[i] else ""
        out.append(f"<tr{mark}>" + "".join(f'<td class="n">{c}</td>' if _numeric(c) else f"<td>{c}</td>" for c in r)
                   + "</tr>")
    return "\n".join(out) + "</table>"


def _numeric(cell: str) -> bool:
    try:
        float(cell)
        return True
    except ValueError:
        return cell in ("-", "inf")


def _scenario_section(folder: Path, name: str, seed) -> str:
    p = folder / SCENARIO_FILE
    facts = [("scenario", escape(str(name))), ("seed", escape(str(seed)))]
    if p.is_file():
        s = _load_json(p)
        road = s.get("road", {})
        facts += [("backend", escape(str(s.get("backend")))), ("duration", f"{_num(s.get('duration_s'), 'g')} s"),
                  ("road", escape(f"{road.get('type')}, {road.get('lanes')} lanes of {road.get('lane_width_m')} m, "
                                  f"{road.get('length_m')} m, limit {road.get('speed_limit_mps')} m/s"))]
        if road.get("ramp"):
            r = road["ramp"]
            facts.append(("on-ramp", escape(f"merge at {r['merge_x_m']} m, acceleration lane {r['accel_lane_length_m']} m, "
                                            f"{r['demand_vph']} veh/h")))
        if road.get("bottleneck"):
            b = road["bottleneck"]
            facts.append(("bottleneck", escape(f"from {b['start_x_m']} m, {b['length_m']} m long, {b['speed_limit_mps']} m/s")))
        t = s.get("traffic", {})
        facts.append(("traffic", escape(f"preset {t.get('preset')}, demand {t.get('demand_vph_per_lane')} veh/h per lane, "
                                        f"mix {t.get('mix')}")))
        e = s.get("ego", {})
        facts.append(("ego", escape(f"lane {e.get('lane')} (0 = leftmost), starting at {e.get('start_x_m')} m")))
        facts.append(("plans", escape(", ".join(f"{p['name']} ({p['kind']})" for p in s.get("plans", [])))))
        facts.append(("predictor", escape(str(s.get("predictor", {}).get("checkpoint")))))
    else:
        facts.append(("details", '<span class="dim">no scenario.json in this folder</span>'))
    return "<h2 id=\"scenario\">Scenario</h2>\n" + _table(["field", "value"], [[k, v] for k, v in facts], "scenario")


#: the terminal's order of the selectors and predictors (JSON files hold them sorted by name)
_ORDER = ("oracle", "epg_mgcn", "cv", "keep")


def _ordered(d: dict) -> dict:
    return dict(sorted(d.items(), key=lambda kv: (_ORDER.index(kv[0]) if kv[0] in _ORDER else len(_ORDER), kv[0])))


def _selectors_section(selectors: dict, regret: dict | None, warnings: list) -> str:
    selectors = _ordered(selectors)
    regret = _ordered(regret) if regret else regret
    rows = [[escape(s), _num(o.get("collisions"), "d"), _num(o.get("ttc_violations"), "d"),
             _num(o.get("ttc_violations_avoidable"), "d"), _num(o.get("min_gap_m"), ".2f"),
             _num(o.get("progress_m"), ".1f"), _num(o.get("regret"), ".2f"), _num(o.get("regret_score"), ".3f")]
            for s, o in selectors.items()]
    bad = [bool(o.get("collisions")) for o in selectors.values()]
    out = ["<h2 id=\"selectors\">Selectors</h2>",
           "<p>Each selector drives its own closed loop. TTC violations: its chosen plans' true branches below the "
           "0.95 s bound (avoidable: some plan was safe); regret: the share of its decisions where it chose "
           "otherwise than the oracle, and the true score it lost per decision.</p>",
           _table(["selector", "collisions", "TTC viol.", "avoidable", "min gap m", "progress m", "regret", "score lost"],
                  rows, "selectors", bad)]
    if regret:
        cells = [[escape(s), _num(v["differs"], "d"), _num(v["regret"], ".2f"), _num(v["regret_score"], ".4f")]
                 for s, v in regret.items() if s != "decisions"]
        out.append(f"<p>At all {_num(regret.get('decisions'), 'd')} states (every selector judged at every recorded "
                   "state):</p>" + _table(["selector", "differs from the oracle", "regret", "score lost"], cells,
                                         "regret"))
    for w in warnings or []:
        out.append(f'<p class="warn">warning: {escape(w.get("predictor", ""))}: counterfactual ADE '
                   f'{_num(w.get("ade_m"), ".2f")} m is worse than constant velocity\'s {_num(w.get("cv_ade_m"), ".2f")} m. '
                   f'{escape(w.get("advice", ""))}</p>')
    return "\n".join(out)


def _counterfactual_section(cf: dict) -> str:
    cf = _ordered(cf)
    rows = [[escape(p), _num(c.get("ade"), ".2f"), _num(c.get("fde"), ".2f"), _num(c.get("plan_effect_error"), ".2f"),
             _num(c.get("true_plan_effect"), ".2f"), _num(c.get("plan_effect_error_behind"), ".2f"),
             _num(c.get("true_plan_effect_behind"), ".2f")] for p, c in cf.items()]
    out = ["<h2 id=\"counterfactual\">Counterfactual errors</h2>",
           "<p>Every plan of every decision, predicted against true neighbours, in metres; the plan-effect error is the "
           "error of the predicted difference between a plan's and keep's futures.</p>",
           _table(["predictor", "ADE m", "FDE m", "plan-effect error m", "true effect m", "behind: error m",
                   "behind: true effect m"], rows, "counterfactual")]
    preds = list(cf)
    plans = list(dict.fromkeys(p for c in cf.values() for p in c.get("by_plan", {})))
    if plans:
        head = ["plan"] + [h for p in preds for h in (f"{p} ADE m", f"{p} effect err./effect, behind")]
        rows = []
        for plan in plans:
            cells = [escape(plan)]
            for p in preds:
                r = cf[p].get("by_plan", {}).get(plan, {})
                t, e = r.get("true_plan_effect_behind"), r.get("plan_effect_error_behind")
                share = e / t if isinstance(t, (int, float)) and isinstance(e, (int, float)) and t > 0 else None
                cells += [_num(r.get("ade"), ".2f"), "ref" if plan == "keep" else _num(share, ".2f")]
            rows.append(cells)
        out.append("<p>Per plan:</p>" + _table(head, rows, "by-plan"))
    return "\n".join(out)


def _figures_section(folder: Path, index: dict) -> str:
    """Every figure and animation of the folder (the index's captions where it has them)."""
    files = sorted(p for p in folder.iterdir() if p.suffix in (".png", ".gif", ".mp4"))
    order = {"what_if.png": 0, "safety_timeline.png": 2, "error_vs_horizon.png": 3}
    files.sort(key=lambda p: (order.get(p.name, 1), p.name))
    out = ["<h2 id=\"figures\">Figures</h2>"]
    for p in files:
        cap = index.get(p.name, {}).get("caption", p.name)
        out.append(_media(p.name, cap))
    if len(out) == 1:
        out.append('<p class="dim">no figures in this folder</p>')
    return "\n".join(out)


def _media(rel: str, caption: str) -> str:
    src = escape(rel, quote=True)
    tag = (f'<video src="{src}" controls loop muted></video>' if rel.endswith(".mp4")
           else f'<img src="{src}" alt="{escape(caption, quote=True)}">')
    return f'<figure id="{src}">{tag}<figcaption>{escape(caption)} (<a href="{src}">{escape(rel)}</a>)</figcaption></figure>'


def _plans_rows(rows: list[dict], preds: list[str]) -> tuple[list[list[str]], list[bool]]:
    out, bad = [], []
    for r in rows:
        coll = ("yes" if r.get("true_at_fault_collision") == "1" else "hit") if r.get("true_collision") == "1" else "no"
        out.append([escape(r["plan"]), escape(r.get("chosen_by", "").replace("|", ", "))]
                   + [_num(r.get(f"{p}_score"), ".3f") for p in preds]
                   + [_num(r.get("true_score"), ".3f"), coll, _num(r.get("true_min_ttc_s"), ".2f"),
                      _num(r.get("true_min_gap_m"), ".2f")] + [_num(r.get(f"{p}_ade_m"), ".2f") for p in preds])
        bad.append(coll != "no")
    return out, bad


def _plans_head(preds: list[str]) -> list[str]:
    return (["plan", "chosen by"] + [f"{p} score" for p in preds] + ["true score", "collision", "min TTC s", "min gap m"]
            + [f"{p} ADE" for p in preds])


def _predictors_of(rows: list[dict]) -> list[str]:
    return [k[: -len("_score")] for k in (rows[0] if rows else {}) if k.endswith("_score") and k != "true_score"]


def decision_key(t_s: float, selectors: str) -> str:
    """The label of a decision in file names and `FIGURE_INDEX` (`figures.decision_label`)."""
    return f"t{t_s:05.1f}_" + (selectors.replace("|", "-") or "all")


def _decisions_section(folder: Path, rows: list[dict], index: dict) -> tuple[str, str]:
    """The list of decisions (time, group, choices, the chosen plans' worst true event, links to
    the figures of that decision), and the plans table of the what-if's decision."""
    preds = _predictors_of(rows)
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["t_s"], r["selectors"]), []).append(r)
    shows: dict[str, list[str]] = {}
    for rel, meta in index.items():
        if "decision" in meta and (folder / rel).is_file():
            shows.setdefault(meta["decision"], []).append(rel)
    table, bad = [], []
    main = index.get("what_if.png", {}).get("decision")
    plans_html = ""
    for (t, sel), rs in groups.items():
        key = decision_key(float(t), sel)
        chosen = [r for r in rs if r.get("chosen_by")]
        worst = min(chosen or rs, key=lambda r: (r.get("true_collision") != "1", float(r["true_min_ttc_s"])))
        event = ("collision" if worst.get("true_collision") == "1"
                 else f"min TTC {_num(worst['true_min_ttc_s'], '.2f')} s, gap {_num(worst['true_min_gap_m'], '.2f')} m")
        best = max(rs, key=lambda r: float(r["true_score"]))
        links = " ".join(f'<a href="{escape(rel, quote=True)}">{escape(Path(rel).suffix[1:])}</a>'
                         for rel in sorted(shows.get(key, [])))
        table.append([_num(t, ".1f"), escape(sel.replace("|", ", ")),
                      escape("; ".join(f"{r['chosen_by'].replace('|', ', ')}: {r['plan']}" for r in chosen)),
                      escape(worst["plan"]) + ": " + event, escape(best["plan"]) + " " + _num(best["true_score"], ".3f"),
                      links or '<span class="dim">-</span>'])
        bad.append(worst.get("true_collision") == "1" or float(worst["true_min_ttc_s"]) < 0.95)
        if key == main:
            body, b = _plans_rows(rs, preds)
            plans_html = (f"<h2 id=\"plans\">Plans at the what-if's decision (t = {_num(t, '.1f')} s)</h2>\n"
                          + _table(_plans_head(preds), body, "plans", b))
    html = ("<h2 id=\"decisions\">Decisions</h2>\n<p>One row per decision and selector group; red rows: a chosen "
            "plan's true branch collided or fell below the TTC bound. Links: the figures of that decision.</p>\n"
            + _table(["t s", "group", "choices", "worst chosen plan (true)", "best plan (true score)", "what-if"],
                     table, "decisions", bad))
    return html, plans_html


def _run_body(folder: Path) -> tuple[str, list[str]]:
    summ = _load_json(folder / "summary.json")
    index = _load_json(folder / FIGURE_INDEX) if (folder / FIGURE_INDEX).is_file() else {}
    rows = _rows(folder / "decisions.csv") if (folder / "decisions.csv").is_file() else []
    decisions, plans = _decisions_section(folder, rows, index) if rows else ("", "")
    title = f"epgsim run: {summ.get('scenario')}, seed {summ.get('seed')}"
    return title, [_scenario_section(folder, summ.get("scenario"), summ.get("seed")),
                   f"<p>{_num(summ.get('decisions'), 'd')} decisions; largest ego path deviation "
                   f"{_num(summ.get('ego_path_max_deviation_m'), '.2e')} m.</p>",
                   _selectors_section(summ.get("selectors", {}), summ.get("regret_all_states"), summ.get("warnings", [])),
                   _counterfactual_section(summ.get("counterfactual", {})), _figures_section(folder, index), plans,
                   decisions]


def _seeds_body(folder: Path) -> tuple[str, list[str]]:
    agg = _load_json(folder / "selectors.json")
    seeds = agg.get("seeds", [])
    title = f"epgsim seeds: {agg.get('scenario')}, seeds {', '.join(map(str, seeds))}"
    cf = _ordered(agg.get("counterfactual", {}))
    rows = [[escape(p), _num(c.get("ade"), ".3f"), _num(c.get("fde"), ".3f"), _num(c.get("plan_effect_share"), ".3f"),
             _num(c.get("plan_effect_share_behind"), ".3f")] for p, c in cf.items()]
    per = []
    for run in agg.get("per_run", []):
        seed = run.get("seed")
        sub = folder / f"seed-{seed}"
        link = (f'<a href="seed-{seed}/{REPORT}">report</a>' if (sub / REPORT).is_file() else '<span class="dim">-</span>')
        per.append([_num(seed, "d")] + [f"{_num(v.get('collisions'), 'd')} / {_num(v.get('ttc_violations'), 'd')}"
                                        for k, v in _ordered(run).items() if k != "seed"] + [link])
    sels = [k for k in _ordered((agg.get("per_run") or [{}])[0]) if k != "seed"]
    return title, [_scenario_section(folder, agg.get("scenario"), ", ".join(map(str, seeds))),
                   _selectors_section(agg.get("selectors", {}), agg.get("regret_all_states"), agg.get("warnings", [])),
                   "<h2 id=\"counterfactual\">Counterfactual errors over the seeds</h2>"
                   + _table(["predictor", "ADE m", "FDE m", "plan-effect error / effect", "behind the ego"], rows,
                            "counterfactual"),
                   "<h2 id=\"seeds\">Per seed: collisions / TTC violations</h2>"
                   + _table(["seed", *sels, "its run"], per, "per-seed")]


def _compare_body(folder: Path) -> tuple[str, list[str]]:
    rows = _rows(folder / "plans.csv")
    index = _load_json(folder / FIGURE_INDEX) if (folder / FIGURE_INDEX).is_file() else {}
    preds = _predictors_of(rows)
    t = rows[0]["t_s"] if rows else "?"
    body, bad = _plans_rows(rows, preds)
    scen = _load_json(folder / SCENARIO_FILE) if (folder / SCENARIO_FILE).is_file() else {}
    return (f"epgsim compare: {scen.get('name', folder.name)} at t = {t} s",
            [_scenario_section(folder, scen.get("name", "?"), scen.get("seed", "?")),
             "<h2 id=\"plans\">Plans</h2>" + _table(_plans_head(preds), body, "plans", bad),
             _figures_section(folder, index)])
