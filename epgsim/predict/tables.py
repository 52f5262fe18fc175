"""The accuracy tables (accuracy.md, accuracy.json) of a directory of `epgsim eval` reports,
and the training record of a checkpoint (``python -m epgsim.predict.tables``).

What the tables show is data, not code: a sections file (the project's:
configs/accuracy_tables.yaml, `DEFAULT_SECTIONS`) lists the sections, their titles, the eval JSON
files of DIR each reads, the rows and the text above them (`Sections`); `write_accuracy_tables`
reads it and the files it names and writes DIR/accuracy.md and DIR/accuracy.json.

``table [DIR] [--sections FILE]``: `write_accuracy_tables` (`epgsim tables` does the same; DIR
defaults to results/benchmarks, FILE to configs/accuracy_tables.yaml, both relative to the
current directory).
``split-ngsim SRC DST``: the distinct NGSIM files of SRC (byte-identical copies dropped),
sorted by name, alternately into DST/finetune and DST/test (and all of them into DST/all).
``history CKPT``: a checkpoint's training record (epochs, validation ADE, wall time), every
stage it was fine-tuned from first.
``plan-signal DATA OUT``: how much the ego's plan moves its neighbours in a generated dataset
(`plan_signal`), written to OUT (JSON).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from epgsim.atomic import write_json, write_text
from epgsim.errors import UserError
from epgsim.inputs import load_yaml

#: the project's sections file (`Sections`), relative to the current directory as the default
#: tables directory is (``epgsim tables``, run from the repository root)
DEFAULT_SECTIONS = Path("configs/accuracy_tables.yaml")
#: the project's tables directory
DEFAULT_DIR = Path("results/benchmarks")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SetSection(_Strict):
    """One test set's table: the rows of ``files`` (eval reports of one test set, merged in
    order: a later file's model replaces an earlier one's of the same name; `_merged`)."""

    key: str  # its key in accuracy.json
    title: str
    files: tuple[str, ...] = Field(min_length=1)


class PlanSignalSection(_Strict):
    """`plan_signal` of a test set (``python -m epgsim.predict.tables plan-signal``)."""

    key: str
    file: str
    label: str  # "The plan signal in the <label> synthetic test set"


class AblationColumn(_Strict):
    """An extra ADE column of `FinetunedAblationSection`: the same rows in another report."""

    header: str
    file: str


class FinetunedAblationSection(_Strict):
    """The ablation rows zero-shot (``A1``) and fine-tuned (``A1<finetuned_suffix>``) in one
    report, with extra ADE columns from others."""

    key: str
    title: str
    file: str
    text: str = ""  # after "`FILE`: N windows; "
    finetuned_suffix: str = "_finetuned"
    columns: tuple[AblationColumn, ...] = ()


class AblationSection(_Strict):
    """The ablation rows of one report."""

    key: str
    title: str
    file: str


class Sections(_Strict):
    """A sections file (configs/accuracy_tables.yaml): what accuracy.md shows, in this order:
    the test-set sections, the plan signals, the fine-tuned ablations, the ablations, and the
    training record of ``training_checkpoint`` (`epgsim.predict.checkpoint.resolve`:
    ``default`` is the shipped one; none: no training section). Sections whose files are missing are left out."""

    intro: str = ""  # markdown between the title and the sections
    rows: tuple[str, ...] = Field(min_length=1)  # the models shown, in this order
    components: dict[str, str] = {}  # ablation row -> its components
    test_sets: tuple[SetSection, ...] = ()
    plan_signal: tuple[PlanSignalSection, ...] = ()
    finetuned_ablations: tuple[FinetunedAblationSection, ...] = ()
    ablations: tuple[AblationSection, ...] = ()
    training_checkpoint: str | None = None


def load_sections(path: str | Path) -> Sections:
    """Read and validate a sections file; a one-line `UserError` names the file (and the field
    or the YAML error's place)."""
    path = Path(path)
    data = load_yaml(path)  # `epgsim.inputs.InputError`, a UserError naming the file
    if not isinstance(data, dict):
        raise UserError(f"{path}: must be a mapping of keys to values")
    try:
        return Sections.model_validate(data)
    except ValidationError as e:
        from epgsim.scenario import format_validation_error

        raise UserError(f"{path}: " + "; ".join(format_validation_error(err) for err in e.errors())) from None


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


def _nan_for_null(value):
    """A report as epgsim wrote it, its nulls (non-finite numbers, `epgsim.atomic.json_safe`)
    back as NaN, so that the tables show them as "-"."""
    if value is None:
        return float("nan")
    if isinstance(value, dict):
        return {k: _nan_for_null(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_for_null(v) for v in value]
    return value


def read_report(path: Path) -> dict:
    """An eval (or plan-signal) report written by epgsim, NaN where it holds null."""
    return _nan_for_null(json.loads(path.read_text()))


def _merged(d: Path, names: tuple[str, ...]) -> dict | None:
    """The eval reports ``names`` of DIR merged (`SetSection`); None if one is missing.
    Reports of different test sets are an error."""
    if not all((d / n).is_file() for n in names):
        return None
    reps = [read_report(d / n) for n in names]
    if len({(r["windows"], r["windows_planned"]) for r in reps}) > 1:
        raise ValueError(f"{', '.join(names)}: not the same test set (window counts differ)")
    out = dict(reps[-1])
    out["models"] = {k: v for r in reps for k, v in r["models"].items()}
    return out


def write_accuracy_tables(directory: str | Path = DEFAULT_DIR,
                          sections: str | Path = DEFAULT_SECTIONS) -> tuple[Path, Path]:
    """DIR/accuracy.md and DIR/accuracy.json from the sections file ``sections`` (`Sections`;
    default configs/accuracy_tables.yaml, relative to the current directory) and the eval
    reports of DIR it names (paths relative to DIR). Returns the two paths. A missing or bad
    sections file, or a DIR that is not a directory: a `UserError` naming it."""
    d, sections = Path(directory), Path(sections)
    spec = load_sections(sections)
    if not d.is_dir():
        raise UserError(f"{d}: not a directory")
    rows_of = spec.rows
    out: dict = {}
    md = ["# Prediction accuracy", "",
          f"Generated by `epgsim tables DIR --sections {sections.as_posix()}` (DIR: this file's directory)",
          "from that sections file and the `epgsim eval` JSON files in DIR it names; edit those, not this file.", ""]
    if spec.intro.strip():
        md += [*spec.intro.strip().splitlines(), ""]
    for sec in spec.test_sets:
        rep = _merged(d, sec.files)
        if rep is None:
            continue
        rows = {n: _row(rep["models"][n]) for n in rows_of if n in rep["models"]}
        out[sec.key] = {"windows": rep["windows"], "windows_planned": rep["windows_planned"], "models": rows}
        files = " + ".join(f"`{n}`" for n in sec.files)
        md += [f"## {sec.title}", "", f"{files}: {rep['windows']} windows ({rep['windows_planned']} planned); metres.", "",
               "| model | ADE | FDE@5s | RMSE@1s | @2s | @3s | @4s | @5s | cat.-weighted ADE | ADE planned | ADE planned, behind |",
               "|---|---|---|---|---|---|---|---|---|---|---|"]
        for n, r in rows.items():
            md.append(f"| {n} | {r['ade']:.3f} | {r['fde5']:.3f} | " + " | ".join(f"{r['rmse_s'][k]:.3f}" for k in "12345")
                      + f" | {r['category_weighted_ade']:.3f} | {_f(r['planned_ade'])} | {_f(r['planned_behind_ade'])} |")
        if "cv" in rows and "epg_mgcn" in rows:
            c, e = rows["cv"], rows["epg_mgcn"]
            md += ["", f"EPG-MGCN / CV: ADE {e['ade'] / c['ade']:.3f}, RMSE@5s {e['rmse_s']['5'] / c['rmse_s']['5']:.3f}."]
        if "no_plan" in rows and "epg_mgcn" in rows and rep["windows_planned"]:
            n_, e = rows["no_plan"], rows["epg_mgcn"]
            md += [f"Planned windows: EPG-MGCN ADE {100 * (1 - e['planned_ade'] / n_['planned_ade']):.1f}% lower than no-plan; "
                   f"neighbours behind the ego {100 * (1 - e['planned_behind_ade'] / n_['planned_behind_ade']):.1f}% lower."]
        effect = {n: rep["models"][n]["plan_effect"] for n in rows_of if "plan_effect" in rep["models"].get(n, {})}
        if effect:
            out[sec.key]["plan_effect"] = effect
            out[sec.key]["decision_groups"] = rep["decision_groups"]
            md += ["", f"Offline plan-effect error over the set's {rep['decision_groups']} decisions (each branch "
                   f"against the main line's window from the same history; error / true effect; `epgsim eval`): "
                   + "; ".join(f"{n} {e['all']['share']:.3f} of all neighbours, {e['behind']['share']:.3f} behind the ego"
                               for n, e in effect.items()) + "."]
        md.append("")
    for sec in spec.plan_signal:
        f = d / sec.file
        if not f.is_file():
            continue
        ps = read_report(f)
        out[sec.key] = ps
        md += [f"## The plan signal in the {sec.label} synthetic test set", "",
               f"{ps['pairs']} decisions where a natural window and a planned branch share their history: the "
               f"neighbours' two futures differ by {ps['all_m']:.3f} m on average (ADE between them; "
               f"{ps['all_n']} neighbours), {ps['behind_m']:.3f} m behind the ego ({ps['behind_n']}), "
               f"{ps['behind_same_lane_m']:.3f} m behind it in its lane ({ps['behind_same_lane_n']}).", ""]
    for sec in spec.finetuned_ablations:
        f = d / sec.file
        if not f.is_file():
            continue
        rep = read_report(f)
        ft = sec.finetuned_suffix
        rows = {a: {"zero_shot": _row(rep["models"][a]), "finetuned": _row(rep["models"][f"{a}{ft}"])}
                for a in spec.components if a in rep["models"] and f"{a}{ft}" in rep["models"]}
        out[sec.key] = {"windows": rep["windows"], "models": rows}
        extra = [read_report(d / c.file)["models"] if (d / c.file).is_file() else {} for c in sec.columns]
        ade = lambda models, a: f"{models[a]['ade']:.3f}" if a in models else "-"  # noqa: E731
        md += [f"## {sec.title}", "", f"`{sec.file}`: {rep['windows']} windows; {sec.text}".rstrip(), "",
               "| row | components | ADE zero-shot | RMSE@5s zero-shot | ADE fine-tuned | RMSE@5s fine-tuned |"
               + "".join(f" {c.header} |" for c in sec.columns),
               "|---|---|---|---|---|---|" + "---|" * len(sec.columns)]
        md += [f"| {a} | {spec.components[a]} | {r['zero_shot']['ade']:.3f} | {r['zero_shot']['rmse_s']['5']:.3f} | "
               f"{r['finetuned']['ade']:.3f} | {r['finetuned']['rmse_s']['5']:.3f} |"
               + "".join(f" {ade(m, a)} |" for m in extra) for a, r in rows.items()]
        md.append("")
    for sec in spec.ablations:
        f = d / sec.file
        if not f.is_file():
            continue
        rep = read_report(f)
        rows = {a: _row(rep["models"][a]) for a in spec.components if a in rep["models"]}
        out[sec.key] = {"windows": rep["windows"], "models": rows}
        md += [f"## {sec.title}", "", f"`{sec.file}`.", "",
               "| row | components | ADE | FDE@5s | RMSE@5s | ADE planned, behind |", "|---|---|---|---|---|---|"]
        md += [f"| {a} | {spec.components[a]} | {r['ade']:.3f} | {r['fde5']:.3f} | {r['rmse_s']['5']:.3f} | {_f(r['planned_behind_ade'])} |"
               for a, r in rows.items()]
        md.append("")
    if spec.training_checkpoint:
        md += _training_section(out, spec.training_checkpoint)
    paths = d / "accuracy.md", d / "accuracy.json"
    write_text(paths[0], "\n".join(md) + "\n")
    write_json(paths[1], out)
    return paths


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
    its path (older checkpoints have no ``init_record``) is read from that path if it exists,
    else left out."""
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
    # the step counts: a snapshot's own record, else the epochs' (older records have none)
    steps = meta["snapshot"]["step"] if meta.get("snapshot") else sum(h.get("steps", 0) for h in hist)
    length = f"{len(hist)} epoch(s)" + (f", {steps} optimiser steps" if steps else "")
    if cfg.get("max_steps"):
        length += f" (max_steps {cfg['max_steps']})"
    extra = f"; plan-effect loss on the groups of `{meta['pair_data']['path']}`" if meta.get("pair_data") else ""
    md = [f"{meta['model_name']}, {meta['data']['train_windows']} training windows, {length}, "
          f"{cfg.get('threads')} threads{extra}: {record_wall_s(meta) / 60:.1f} min of training loop "
          f"(`epgsim train`'s own clock, over every resumed run; best validation ADE {meta['val']['ade']:.4f} m).", "",
          "| epoch | train loss (with the weighted pair loss where it is on) | validation ADE "
          "| validation plan-effect error / true effect | lr after | wall s (cumulative per run) |",
          "|---|---|---|---|---|---|"]

    def effect(h: dict) -> str:  # recorded where the validation split has decision groups (not in older records)
        if "val_plan_effect_error" not in h:
            return "-"
        return f"{h['val_plan_effect_error']:.3f} / {h['val_true_plan_effect']:.3f} m"

    def num(h: dict, key: str, fmt: str) -> str:  # a snapshot's row has no epoch loss or rate
        return format(h[key], fmt) if key in h else "-"

    return md + [f"| {h['epoch']}{' (step ' + str(h['step']) + ', snapshot)' if 'step' in h else ''} | "
                 f"{num(h, 'train_loss', '.3f')} | {h['val_ade']:.4f} | {effect(h)} | {num(h, 'lr', 'g')} | {h['wall_s']:.0f} |"
                 for h in hist]


def _training_section(out: dict, checkpoint: str) -> list[str]:
    """What training ``checkpoint`` took (``default``: the shipped one), from its own metadata."""
    from epgsim.predict.checkpoint import load, resolve

    _, _, meta = load(resolve(checkpoint))
    chain = [m for m in training_chain(meta) if m.get("history")]
    if not chain:
        return []
    out["training_default" if checkpoint == "default" else "training"] = {
        "wall_s": sum(record_wall_s(m) for m in chain), "val_ade": meta["val"]["ade"],
        "stages": [{"data": m["data"]["path"], "content_hash": m["data"]["content_hash"],
                    "train_windows": m["data"]["train_windows"], "epochs": len(m["history"]),
                    "threads": m["train_config"].get("threads"), "wall_s": record_wall_s(m),
                    "train_config": m["train_config"], "history": m["history"]} for m in chain]}
    title = "the default checkpoint" if checkpoint == "default" else f"`{checkpoint}`"
    md = [f"## Training {title}", "",
          f"{len(chain)} stage(s), {sum(record_wall_s(m) for m in chain) / 60:.1f} min of training loop in all "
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


def main(argv: list[str]) -> None:
    if not argv:
        raise SystemExit(__doc__)
    cmd, *args = argv
    if cmd == "split-ngsim":
        split_ngsim(Path(args[0]), Path(args[1]))
    elif cmd == "table":
        import argparse

        parser = argparse.ArgumentParser(prog="python -m epgsim.predict.tables table")
        parser.add_argument("directory", nargs="?", default=str(DEFAULT_DIR), metavar="DIR")
        parser.add_argument("--sections", default=str(DEFAULT_SECTIONS), metavar="FILE")
        ns = parser.parse_args(args)  # a usage error: exit 2
        try:
            for p in write_accuracy_tables(ns.directory, sections=ns.sections):
                print(p)
        except UserError as e:
            print(f"error: {e}", file=sys.stderr)
            raise SystemExit(2) from None
    elif cmd == "history":  # every stage, first trained first
        from epgsim.predict.checkpoint import load

        for stage in training_chain(load(args[0])[2]):
            print("\n".join(training_record(stage)) + "\n")
    elif cmd == "plan-signal":
        from epgsim.data.dataset import open_windows

        write_json(Path(args[1]), plan_signal(open_windows(args[0])))
    else:
        raise SystemExit(f"unknown command {cmd!r}")


if __name__ == "__main__":
    main(sys.argv[1:])
