"""`epgsim bench accuracy`: the accuracy matrix (`epgsim.predict.matrix`), declared like every
bench command (`epgsim.cli.bench_cmds.bench_command`)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from epgsim.atomic import check_writable_file, write_text
from epgsim.cli.bench_cmds import bench_command
from epgsim.errors import UserError

ROOT_SHARED = Path("..") / "shared" / "data"


def _predictors(checkpoints: tuple[str, ...]) -> dict:
    from epgsim.predict import checkpoint as ck
    from epgsim.predict.evaluation import cv_predictor, torch_predictor

    predictors = {"cv": cv_predictor()}
    for spec in checkpoints or ("epg_mgcn=default",):
        name, _, path = spec.rpartition("=")
        try:
            model, _cfg, extra = ck.load(ck.resolve(path))
        except ck.CheckpointError as e:
            raise UserError(f"--checkpoint: {e}") from None
        predictors[name or extra.get("model_name", Path(path).stem)] = torch_predictor(model)
    return predictors


@bench_command(
    "accuracy", "accuracy_matrix.json",
    click.option("--checkpoint", "checkpoints", multiple=True, default=(), metavar="NAME=PATH",
                 help="a row (repeat; PATH or 'default'); default: epg_mgcn=default; cv is always a row"),
    click.option("--scenarios", default="scenarios/*.yaml", show_default=True,
                 help="the scenario columns: a glob or comma-separated files"),
    click.option("--ngsim", type=click.Path(file_okay=False), default=str(ROOT_SHARED / "ngsim_us101_dev"),
                 show_default=True, help="real NGSIM excerpts: their judging half is a column ('' for none)"),
    click.option("--scenes", type=click.Path(file_okay=False), default=str(ROOT_SHARED / "sumo_us101_scenes"),
                 show_default=True, help="SUMO scenes (DIR/*/*.sumo.cfg) played as a column ('' for none)"),
    click.option("--episodes", type=click.IntRange(1, 1000), default=2, show_default=True,
                 help="fresh episodes per scenario column"),
    click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=9000, show_default=True,
                 help="their base seed (not the training data's)"),
    click.option("--data-dir", type=click.Path(file_okay=False), default="data/matrix", show_default=True,
                 help="where the columns' generated data are kept (reused when their settings match)"),
    click.option("--workers", type=click.IntRange(1, 64), default=2, show_default=True),
    click.option("--markdown", type=click.Path(dir_okay=False), default="results/benchmarks/accuracy_matrix.md",
                 show_default=True, help="the matrix as a markdown table"),
    summary=lambda m: f"{len(m['rows'])} rows x {len(m['columns'])} columns",
)
def bench_accuracy(checkpoints, scenarios, ngsim, scenes, episodes, seed, data_dir, workers, markdown, log) -> dict:
    """The accuracy matrix: CV and each checkpoint on fresh seeds of every shipped scenario, the
    real NGSIM excerpts' judging half and the shared US-101 SUMO scenes; ADE, FDE, RMSE@1-5 s per
    category, and each row against CV."""
    from epgsim.predict import matrix as mx

    check_writable_file(markdown)
    import glob

    files = [Path(p) for part in scenarios.split(",") if part for p in sorted(glob.glob(part))]
    files = [f for f in files if f.is_file()]
    if not files and not ngsim and not scenes:
        raise UserError(f"--scenarios: no scenario file matches {scenarios!r}")
    predictors = _predictors(checkpoints)
    data = Path(data_dir)
    columns = [mx.scenario_column(f, data, episodes, seed, workers, log) for f in files]
    if ngsim and Path(ngsim).is_dir():
        columns.append(mx.ngsim_column(Path(ngsim)))
    if scenes and Path(scenes).is_dir():
        columns.append(mx.scenes_column(Path(scenes), data, workers, log))
    m = mx.matrix(predictors, columns, log)
    m["episodes"], m["seed"] = episodes, seed
    args = sys.argv[sys.argv.index("accuracy") + 1:] if "accuracy" in sys.argv else []
    write_text(markdown, mx.to_markdown(m, shlex.join(["epgsim", "bench", "accuracy", *args])))
    log(f"wrote {markdown}")
    return m


COMMANDS: tuple = ()  # bench_command registers `accuracy` on the bench group itself
