"""The accuracy tables of results/benchmarks/ (``python -m epgsim.evaluate.accuracy``).

``split-ngsim SRC DST``: the distinct NGSIM files of SRC (byte-identical copies dropped),
sorted by name, alternately into DST/finetune and DST/test (and all of them into DST/all).
``table DIR``: reads the `SECTIONS`' eval files of DIR (eval_synthetic_default.json, ...; written by
`epgsim eval`), eval_ablation_v3.json, eval_ablation.json, DIR/plan_signal_v3.json, plan_signal.json and the default checkpoint's training record, and writes
DIR/accuracy.md and DIR/accuracy.json.
``history CKPT``: a checkpoint's training record (epochs, validation ADE, wall time).
``plan-signal DATA OUT``: how much the ego's plan moves its neighbours in a generated dataset
(`plan_signal`), written to OUT (JSON).
"""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict
import shutil
import sys
from pathlib import Path

import numpy as np

ROWS = ("cv", "vlstm", "vlstm_finetuned", "no_plan", "no_plan_finetuned", "epg_mgcn", "epg_mgcn_pair_lib", "epg_mgcn_pair_b5",
        "epg_mgcn_v3data", "epg_mgcn_v2data", "epg_mgcn_finetuned")
ABLATIONS = {"A1": "G^D", "A2": "+G^V", "A3": "+G^P", "A4": "+G^C", "A5": "+planning-guided prediction",
             "A6": "+category-specific GRU (full)"}


def split_ngsim(src: Path, dst: Path) -> None:
    unique: dict[str, Path] = {}
    for f in sorted(src.glob("*.csv")):
        unique.setdefault(hashlib.sha256(f.read_bytes()).hexdigest(), f)
    for i, f in enumerate(sorted(unique.values())):
        for sub in ("all", "finetune" if i % 2 == 0 else "test"):
            (dst / sub).mkdir(parents=True, exist_ok=True)
            shutil.copy(f, dst / sub / f.name)


def plan_signal(windows) -> dict:
    """The plan effect in the data itself: at a decision of generation, a natural window and a
    planned branch start from the same history (same scene, time and ego); for the neighbours in
    both, the mean distance [m] between their two futures over the common valid steps (an
    ADE between the natural and the planned future), over all neighbours, those behind the ego
    (local x < 0) and those behind in the ego's lane (|y| < 1.85 m). A model that knew the plan
    perfectly could lower the no-plan model's error on planned windows by at most about this."""
    by_moment = defaultdict(dict)
    for w in windows:
        by_moment[(w.scene_id, round(float(w.t_s), 3), int(w.ids[0]))].setdefault(w.kind, w)
    groups = {"all": [], "behind": [], "behind_same_lane": []}
    pairs = 0
    for kinds in by_moment.values():
        if "natural" not in kinds or "planned" not in kinds:
            continue
        a, b = kinds["natural"], kinds["planned"]
        pairs += 1
        col = {int(v): j for j, v in enumerate(a.ids)}
        for k in range(1, b.n_agents):
            j = col.get(int(b.ids[k]))
            if j is None or j == 0:
                continue
            m = a.future_valid[j] & b.future_valid[k]
            if not m.any():
                continue
            d = float(np.linalg.norm(a.future[j][m] - b.future[k][m], axis=-1).mean())
            x, y = b.history[k, -1]
            groups["all"].append(d)
            if x < 0:
                groups["behind"].append(d)
                if abs(y) < 1.85:
                    groups["behind_same_lane"].append(d)
    return {"pairs": pairs, **{f"{g}_m": float(np.mean(v)) if v else float("nan") for g, v in groups.items()},
            **{f"{g}_n": len(v) for g, v in groups.items()}}


def _row(r: dict) -> dict:
    return {"ade": r["ade"], "fde5": r["fde_s"]["5"], "rmse_s": r["rmse_s"], "category_weighted_ade": r["category_weighted_ade"],
            "planned_ade": r["planned"]["ade"], "planned_behind_ade": r["planned_behind"]["ade"]}


#: the test-set sections of the tables: (accuracy.json key, eval files, title). The rows of
#: several files of one test set are merged, a later file's model replacing an earlier one of
#: the same name: the shipped default's sections (session 10: five-branch data, the pair loss)
#: take V-LSTM, unchanged since session 8, from the v3 files, and the default and no-plan
#: (session 12: trained through the default's two stages, results/benchmarks/same_data/) from
#: their own. The v3 data are those of every model since session 7 (the forking generator); v2 (the
#: generator that reloaded saved states) is kept for the record
SECTIONS = (
    ("synthetic_default", ("eval_synthetic_v3.json", "eval_synthetic_default.json"),
     "Synthetic test set, v3 data (us101_onramp, seeds never used in training): the shipped models"),
    ("ngsim_default", ("eval_ngsim_v3.json", "eval_ngsim_default.json"),
     "Real NGSIM US-101 excerpts, test half (5 distinct scenes): the shipped models"),
    ("ngsim_finetuned", ("ngsim_finetune_baselines/eval_ngsim.json",),
     "Real NGSIM US-101 test half: the baselines and the shipped default, zero-shot and fine-tuned on the "
     "other half (session 17; V-LSTM retrained with session 8's command, its v3 checkpoint not kept; "
     "ngsim_finetune_baselines/reproduce.sh)"),
    ("synthetic_v3", ("eval_synthetic_v3.json",),
     "Synthetic test set, v3 data: the v3 models (the default of sessions 7-9 as epg_mgcn)"),
    ("ngsim_v3", ("eval_ngsim_v3.json",), "Real NGSIM US-101 test half: the v3 models (the default of sessions 7-9 as epg_mgcn)"),
    ("synthetic", ("eval_synthetic.json",), "v2 data (sessions 1-6): synthetic test set, the v2 models"),
    ("ngsim", ("eval_ngsim.json",), "v2 models on the real NGSIM US-101 test half"),
)


def _merged(d: Path, names: tuple[str, ...]) -> dict | None:
    """The eval reports ``names`` of DIR merged (module comment above `SECTIONS`); None if one
    is missing. Reports of different test sets are an error."""
    if not all((d / n).is_file() for n in names):
        return None
    reps = [json.loads((d / n).read_text()) for n in names]
    if len({(r["windows"], r["windows_planned"]) for r in reps}) > 1:
        raise ValueError(f"{', '.join(names)}: not the same test set (window counts differ)")
    out = dict(reps[-1])
    out["models"] = {k: v for r in reps for k, v in r["models"].items()}
    return out


def table(d: Path) -> None:
    out: dict = {}
    md = ["# Prediction accuracy", "", "Generated by `python -m epgsim.evaluate.accuracy table results/benchmarks` from the",
          "`epgsim eval` JSON files beside it; `results/benchmarks/reproduce.sh` reproduces every row.",
          "`epg_mgcn` is the shipped default in the first sections (since session 15: the guided decoder with",
          "lateral inputs at lane scale, 4 epochs on the five-branch data, then 552 steps with the plan-effect",
          "loss at weight 0.25 on library-branch data; README), `epg_mgcn_pair_lib` the default of sessions",
          "10-14 (the paper's decoder; its second stage a whole epoch at weight 1), `epg_mgcn_pair_b5` that with",
          "its epoch on the five-branch data, `epg_mgcn_v3data` the default of sessions 7-9 (v3 data, one branch",
          "per decision), `epg_mgcn_v2data` that of sessions 1-6. In the shipped sections no_plan is trained",
          "through the two stages of the sessions-10-14 default (results/benchmarks/same_data/) and vlstm on",
          "the v3 data; in the v3 sections both baselines are the v3 data's.", "",
          "The real US-101 excerpts (`../shared/data/ngsim_us101_dev`) are split by file (`python -m",
          "epgsim.evaluate.accuracy split-ngsim`): the distinct files (by content hash) in name order, alternately",
          "to the fine-tune half (the 1st, 3rd, ...) and the test half; no scene is in both. Zero-shot rows are",
          "trained on synthetic data only; fine-tuned rows start from their zero-shot checkpoint and train on",
          "the fine-tune half (`--init`, results/benchmarks/train.yaml's settings, 6 epochs, early-stopped on",
          "10% of its windows).", ""]
    for key, names, title in SECTIONS:
        rep = _merged(d, names)
        if rep is None:
            continue
        rows = {n: _row(rep["models"][n]) for n in ROWS if n in rep["models"]}
        out[key] = {"windows": rep["windows"], "windows_planned": rep["windows_planned"], "models": rows}
        files = " + ".join(f"`{n}`" for n in names)
        md += [f"## {title}", "", f"{files}: {rep['windows']} windows ({rep['windows_planned']} planned); metres.", "",
               "| model | ADE | FDE@5s | RMSE@1s | @2s | @3s | @4s | @5s | cat.-weighted ADE | ADE planned | ADE planned, behind |",
               "|---|---|---|---|---|---|---|---|---|---|---|"]
        for n, r in rows.items():
            md.append(f"| {n} | {r['ade']:.3f} | {r['fde5']:.3f} | " + " | ".join(f"{r['rmse_s'][k]:.3f}" for k in "12345")
                      + f" | {r['category_weighted_ade']:.3f} | {_f(r['planned_ade'])} | {_f(r['planned_behind_ade'])} |")
        if "cv" in rows and "epg_mgcn" in rows:
            c, e = rows["cv"], rows["epg_mgcn"]
            md += ["", f"EPG-MGCN / CV: ADE {e['ade'] / c['ade']:.3f}, RMSE@5s {e['rmse_s']['5'] / c['rmse_s']['5']:.3f}."]
        if "no_plan" in rows and "epg_mgcn" in rows and key.startswith("synthetic"):
            n_, e = rows["no_plan"], rows["epg_mgcn"]
            md += [f"Planned windows: EPG-MGCN ADE {100 * (1 - e['planned_ade'] / n_['planned_ade']):.1f}% lower than no-plan; "
                   f"neighbours behind the ego {100 * (1 - e['planned_behind_ade'] / n_['planned_behind_ade']):.1f}% lower."]
        effect = {n: rep["models"][n]["plan_effect"] for n in ROWS if "plan_effect" in rep["models"].get(n, {})}
        if effect:
            out[key]["plan_effect"] = effect
            out[key]["decision_groups"] = rep["decision_groups"]
            md += ["", f"Offline plan-effect error over the set's {rep['decision_groups']} decisions (each branch "
                   f"against the main line's window from the same history; error / true effect; `epgsim eval`): "
                   + "; ".join(f"{n} {e['all']['share']:.3f} of all neighbours, {e['behind']['share']:.3f} behind the ego"
                               for n, e in effect.items()) + "."]
        md.append("")
    for key, label in (("plan_signal_v3", "v3"), ("plan_signal", "v2")):
        f = d / f"{key}.json"
        if not f.is_file():
            continue
        ps = json.loads(f.read_text())
        out[key] = ps
        md += [f"## The plan signal in the {label} synthetic test set", "",
               f"{ps['pairs']} decisions where a natural window and a planned branch share their history: the "
               f"neighbours' two futures differ by {ps['all_m']:.3f} m on average (ADE between them; "
               f"{ps['all_n']} neighbours), {ps['behind_m']:.3f} m behind the ego ({ps['behind_n']}), "
               f"{ps['behind_same_lane_m']:.3f} m behind it in its lane ({ps['behind_same_lane_n']}).", ""]
    f = d / "ablation_ngsim" / "eval_ablation_ngsim.json"
    if f.is_file():
        rep = json.loads(f.read_text())
        rows = {a: {"zero_shot": _row(rep["models"][a]), "finetuned": _row(rep["models"][f"{a}_finetuned"])}
                for a in ABLATIONS if a in rep["models"] and f"{a}_finetuned" in rep["models"]}
        out["ablation_ngsim"] = {"windows": rep["windows"], "models": rows}
        # the same rows on the v3 synthetic test set, and session 8's checkpoints there (reproduction)
        v3 = {}
        for tag, name in (("retrained", "ablation_ngsim/eval_ablation_v3_retrained.json"), ("session8", "eval_ablation_v3.json")):
            if (d / name).is_file():
                v3[tag] = json.loads((d / name).read_text())["models"]
        syn = lambda tag, a: f"{v3[tag][a]['ade']:.3f}" if a in v3.get(tag, {}) else "-"  # noqa: E731
        md += ["## Ablation on the real NGSIM US-101 test half (v3 rows retrained in session 17; "
               "ablation_ngsim/reproduce.sh)", "",
               f"`ablation_ngsim/eval_ablation_ngsim.json`: {rep['windows']} windows; zero-shot, and fine-tuned on the "
               "other half as the default was. The last two columns: the same retrained rows on the v3 synthetic test "
               "set (`ablation_ngsim/eval_ablation_v3_retrained.json`), and session 8's checkpoints of the same command "
               "there (`eval_ablation_v3.json`).", "",
               "| row | components | ADE zero-shot | RMSE@5s zero-shot | ADE fine-tuned | RMSE@5s fine-tuned "
               "| v3 synthetic ADE | session 8's |",
               "|---|---|---|---|---|---|---|---|"]
        md += [f"| {a} | {ABLATIONS[a]} | {r['zero_shot']['ade']:.3f} | {r['zero_shot']['rmse_s']['5']:.3f} | "
               f"{r['finetuned']['ade']:.3f} | {r['finetuned']['rmse_s']['5']:.3f} | {syn('retrained', a)} | "
               f"{syn('session8', a)} |" for a, r in rows.items()]
        md.append("")
    for key, label in (("ablation_v3", "v3"), ("ablation", "v2")):
        f = d / f"eval_{key}.json"
        if not f.is_file():
            continue
        rep = json.loads(f.read_text())
        rows = {a: _row(rep["models"][a]) for a in ABLATIONS if a in rep["models"]}
        out[key] = {"windows": rep["windows"], "models": rows}
        md += [f"## Ablation ({label} synthetic test set, {label} models: 15,000 windows x 3 epochs)", "",
               f"`eval_{key}.json`.", "",
               "| row | components | ADE | FDE@5s | RMSE@5s | ADE planned, behind |", "|---|---|---|---|---|---|"]
        md += [f"| {a} | {ABLATIONS[a]} | {r['ade']:.3f} | {r['fde5']:.3f} | {r['rmse_s']['5']:.3f} | {_f(r['planned_behind_ade'])} |"
               for a, r in rows.items()]
        md.append("")
    md += _training_section(out)
    (d / "accuracy.md").write_text("\n".join(md) + "\n")
    (d / "accuracy.json").write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")


def training_wall_s(history: list[dict]) -> float:
    """Wall seconds of a training from its per-epoch records (cumulative ``wall_s``; the clock
    restarts at each ``--resume``, so the runs are added up)."""
    if not history:
        return 0.0
    return sum(a["wall_s"] for a, b in zip(history, history[1:]) if b["wall_s"] < a["wall_s"]) + history[-1]["wall_s"]


def record_rows(meta: dict) -> list[dict]:
    """One checkpoint's training record: its finished epochs, then, for a snapshot
    (``snapshot_every``), its partial epoch (its ``snapshot`` record)."""
    return list(meta.get("history") or []) + ([meta["snapshot"]] if meta.get("snapshot") else [])


def record_wall_s(meta: dict) -> float:
    """Wall seconds of one checkpoint's training (`training_wall_s` of `record_rows`)."""
    return training_wall_s(record_rows(meta))


def training_chain(meta: dict) -> list[dict]:
    """A checkpoint's training and those it was fine-tuned from (``init_record``, which
    `epgsim train --init` stores), first trained first; a starting checkpoint recorded only by
    its path (before session 10) is read from that path if it exists, else left out."""
    from epgsim.predict.checkpoint import CheckpointError, load, resolve

    chain, seen = [meta], set()
    while chain[0].get("init"):
        rec = chain[0].get("init_record")
        if rec is None:
            path = resolve(chain[0]["init"]).resolve()
            if path in seen:  # fine-tuned in place: the file is this training's own
                break
            seen.add(path)
            try:
                rec = load(path)[2]
            except (CheckpointError, OSError):
                break
            if rec.get("history") == chain[0].get("history"):  # the file was overwritten by this training
                break
        chain.insert(0, rec)
    return chain


def training_record(meta: dict) -> list[str]:
    """A checkpoint's training record (`epgsim train`'s metadata: the training loop's wall time
    per epoch, data loading not included) as a line and a markdown table; [] without one."""
    hist, cfg = record_rows(meta), meta.get("train_config", {})  # a snapshot's partial epoch: a row of its own
    if not hist:
        return []
    # recorded since session 15; a snapshot's own record gives its step count
    steps = meta["snapshot"]["step"] if meta.get("snapshot") else sum(h.get("steps", 0) for h in hist)
    length = f"{len(hist)} epoch(s)" + (f", {steps} optimiser steps" if steps else "")
    if cfg.get("max_steps"):
        length += f" (max_steps {cfg['max_steps']})"
    extra = f"; plan-effect loss on the groups of `{meta['pair_data']['path']}`" if meta.get("pair_data") else ""
    md = [f"{meta['model_name']}, {meta['data']['train_windows']} training windows, {length}, "
          f"{cfg.get('threads')} threads{extra}: {record_wall_s(meta) / 60:.1f} min of training loop "
          f"(`epgsim train`'s own clock, over every resumed run; best validation ADE {meta['val']['ade']:.4f} m).", "",
          "| epoch | train loss (with the weighted pair loss where it is on) | validation ADE | validation plan-effect error / true effect | lr after | wall s (cumulative per run) |",
          "|---|---|---|---|---|---|"]

    def effect(h: dict) -> str:  # recorded since session 10, where the validation split has decision groups
        if "val_plan_effect_error" not in h:
            return "-"
        return f"{h['val_plan_effect_error']:.3f} / {h['val_true_plan_effect']:.3f} m"

    def num(h: dict, key: str, fmt: str) -> str:  # a snapshot's row has no epoch loss or rate
        return format(h[key], fmt) if key in h else "-"

    return md + [f"| {h['epoch']}{' (step ' + str(h['step']) + ', snapshot)' if 'step' in h else ''} | "
                 f"{num(h, 'train_loss', '.3f')} | {h['val_ade']:.4f} | {effect(h)} | {num(h, 'lr', 'g')} | {h['wall_s']:.0f} |"
                 for h in hist]


def _training_section(out: dict) -> list[str]:
    """What training the shipped default checkpoint took, from its own metadata."""
    from epgsim.predict.checkpoint import DEFAULT_CHECKPOINT, load

    _, _, meta = load(DEFAULT_CHECKPOINT)
    chain = [m for m in training_chain(meta) if m.get("history")]
    if not chain:
        return []
    out["training_default"] = {
        "wall_s": sum(record_wall_s(m) for m in chain), "val_ade": meta["val"]["ade"],
        "stages": [{"data": m["data"]["path"], "content_hash": m["data"]["content_hash"],
                    "train_windows": m["data"]["train_windows"], "epochs": len(m["history"]),
                    "threads": m["train_config"].get("threads"), "wall_s": record_wall_s(m),
                    "train_config": m["train_config"], "history": m["history"]} for m in chain]}
    md = ["## Training the default checkpoint", "",
          f"{len(chain)} stage(s), {out['training_default']['wall_s'] / 60:.1f} min of training loop in all "
          f"(each from the previous stage's weights, `epgsim train --init`).", ""]
    for k, m in enumerate(chain, 1):
        md += [f"Stage {k}: `{m['data']['path']}` (content hash {m['data']['content_hash'][:12]}...), "
               f"{_config_line(m['train_config'])}.", "", *training_record(m), ""]
    return md


def _config_line(cfg: dict) -> str:
    keep = ("lr", "epochs", "lr_milestones", "batch_size", "pair_loss_weight", "pair_groups", "planned_behind_weight")
    return ", ".join(f"{k} {cfg[k]}" for k in keep if k in cfg)


def _f(v: float) -> str:
    return "-" if v != v else f"{v:.3f}"


if __name__ == "__main__":
    cmd, *args = sys.argv[1:]
    if cmd == "split-ngsim":
        split_ngsim(Path(args[0]), Path(args[1]))
    elif cmd == "table":
        table(Path(args[0]))
    elif cmd == "history":  # every stage, first trained first
        from epgsim.predict.checkpoint import load

        for stage in training_chain(load(args[0])[2]):
            print("\n".join(training_record(stage)) + "\n")
    elif cmd == "plan-signal":
        from epgsim.data.dataset import open_windows

        Path(args[1]).write_text(json.dumps(plan_signal(open_windows(args[0])), indent=2, sort_keys=True) + "\n")
    else:
        raise SystemExit(f"unknown command {cmd!r}")
