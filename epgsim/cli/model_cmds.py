"""`epgsim train`, `epgsim eval` and `epgsim tables`: train a predictor, measure checkpoints
against constant velocity, and write the accuracy tables of results/benchmarks/."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from epgsim.atomic import check_writable_dir, check_writable_file, write_json
from epgsim.errors import UserError


@click.command()
@click.option("--data", required=True, type=click.Path(exists=True), help="generated dataset directory or NGSIM CSV")
@click.option("--config", "config_file", type=click.Path(dir_okay=False, exists=True), default=None, help="training config YAML")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="checkpoint to write")
@click.option("--model", default=None, help="epg_mgcn | epg_mgcn_plan_decoder | epg_mgcn_plan_kind | no_plan | vlstm | "
              "A1..A6 (overrides the config; model settings such as lateral_scale go in --config)")
@click.option("--epochs", type=click.IntRange(1, 1000), default=None, help="overrides the config")
@click.option("--max-windows", type=click.IntRange(1), default=None, help="deterministic subsample of the data")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None)
@click.option("--resume", is_flag=True, help="continue from OUT and OUT.state")
@click.option("--init", "init_ckpt", default=None, help="start from this checkpoint's weights (fine-tuning)")
def train(data, config_file, out, model, epochs, max_windows, seed, resume, init_ckpt) -> int:
    """Train a predictor (Adam, step decay, validation split by episode, early stopping)."""
    from epgsim.predict.train import load_train_config
    from epgsim.predict.train import train as run

    check_writable_file(out)
    cfg = load_train_config(config_file, model=model, epochs=epochs, max_windows=max_windows, seed=seed)
    meta = run(cfg, data, out, resume=resume, progress=sys.stderr.isatty(), log=click.echo, init=init_ckpt)
    click.echo(f"best validation ADE {meta['val']['ade']:.3f} m on {meta['data']['val_windows']} windows; wrote {out}")
    return 0


@click.command("eval")
@click.option("--checkpoint", "checkpoints", multiple=True, default=("default",), show_default=True,
              help="checkpoint path or 'default'; repeat to compare several (NAME=PATH names a row)")
@click.option("--data", required=True, type=click.Path(exists=True), help="generated dataset directory or NGSIM CSV")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default=None)
@click.option("--plots", type=click.Path(file_okay=False), default=None, help="directory for the error-versus-horizon PNG")
@click.option("--max-windows", type=click.IntRange(1), default=None, help="deterministic subsample of the data")
def eval_cmd(checkpoints, data, json_out, plots, max_windows) -> int:
    """ADE, FDE and RMSE at 1-5 s of the checkpoint(s) and constant velocity, side by side."""
    from epgsim.data.dataset import open_windows
    from epgsim.data.windows import target_points
    from epgsim.predict import checkpoint as ck
    from epgsim.predict.evaluation import cv_predictor, evaluate, format_table, plot_error_vs_horizon, torch_predictor
    from epgsim.predict.train import subsample

    if json_out:
        check_writable_file(json_out)
    if plots:
        check_writable_dir(plots)
    predictors = {"cv": cv_predictor()}
    for spec in checkpoints:
        name, _, path = spec.rpartition("=")
        try:
            model, _cfg, extra = ck.load(ck.resolve(path))
        except ck.CheckpointError as e:
            raise UserError(str(e)) from None
        row = name or extra.get("model_name", Path(path).stem)
        predictors[row] = torch_predictor(model)
        click.echo(f"{row}: {path}: {ck.trained_on(extra)}")
    windows = subsample(open_windows(data), max_windows, 0)
    if not windows:
        raise UserError(f"{data}: no windows")
    if target_points(windows) == 0:
        raise UserError(f"{data}: no neighbour with a future in its {len(windows)} windows (one vehicle alone, or "
                        f"too short a recording?): nothing to evaluate")
    report = evaluate(predictors, windows)
    report["data"] = data
    click.echo(format_table(report))
    if json_out:
        write_json(json_out, report)
        click.echo(f"wrote {json_out}")
    if plots:
        plot_error_vs_horizon(report, Path(plots) / "error_vs_horizon.png")
        click.echo(f"wrote {plots}/error_vs_horizon.png")
    return 0


@click.command()
@click.argument("directory", metavar="[DIR]", type=click.Path(file_okay=False), default="results/benchmarks")
@click.option("--sections", metavar="FILE", default="configs/accuracy_tables.yaml", show_default=True,
              help="the YAML of the sections, rows, titles and eval files of DIR the tables show")
def tables(directory: str, sections: str) -> int:
    """Write DIR/accuracy.md and DIR/accuracy.json, the accuracy tables of the `epgsim eval`
    reports of DIR that the sections file names (default DIR: results/benchmarks; both paths
    relative to the current directory)."""
    from epgsim.predict.tables import write_accuracy_tables

    md, js = write_accuracy_tables(Path(directory), sections=Path(sections))
    click.echo(f"wrote {md}, {js}")
    return 0


COMMANDS = (train, eval_cmd, tables)
