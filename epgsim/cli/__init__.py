"""The `epgsim` command line. Bad input: one message naming the file and field, exit 2."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import click

from epgsim.atomic import write_json
from epgsim.errors import UserError
from epgsim.scenario import ScenarioError, load_scenario


def _default_out(scenario, what: str) -> Path:
    return Path(scenario.output.dir) / f"{scenario.name}-{what}-{time.strftime('%Y%m%d-%H%M%S')}"


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="epgsim")
def cli() -> None:
    """epgsim: closed-loop highway simulation with what-if ego planning."""


@cli.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
def validate(files: tuple[str, ...]) -> int:
    """Check scenario FILES: `ok` per file, or every error with its field path."""
    bad = False
    for f in files:
        try:
            load_scenario(f)
            click.echo(f"{f}: ok")
        except ScenarioError as e:
            bad = True
            for line in e.errors:
                click.echo(f"{f}: {line}", err=True)
    return 2 if bad else 0


def _predictors(sc, extra: tuple[tuple[str, str], ...] = ()) -> dict:
    """The closed loop's predictors: the scenario's checkpoint as ``epg_mgcn``, constant velocity
    as ``cv``, and ``extra`` checkpoints by name (``--predictor``). One torch thread: the
    simulation processes take the cores, and the predictions are the same whatever ``--workers`` is."""
    import torch

    from epgsim.predict import checkpoint as ck
    from epgsim.predict.base import ConstantVelocityPredictor, TorchPredictor

    torch.set_num_threads(1)

    def load(path: str, field: str):
        try:
            return TorchPredictor(ck.load(ck.resolve(path))[0]).predict
        except ck.CheckpointError as e:
            raise UserError(f"{field}: {e}") from None

    out = {"epg_mgcn": load(sc.predictor.checkpoint, "predictor.checkpoint"), "cv": ConstantVelocityPredictor().predict}
    for name, path in extra:
        out[name] = load(path, f"--predictor {name}")
    return out


def _predictor_loader(sc, extra: tuple[tuple[str, str], ...] = ()) -> Callable[[], dict]:
    """`_predictors`, loaded on the first call (the closed loop calls it while a worker warms
    the traffic up: torch's import and the checkpoint cost seconds), the same dict after."""
    loaded: dict = {}

    def load() -> dict:
        if not loaded:
            loaded.update(_predictors(sc, extra))
        return loaded

    return load


#: names the closed loop gives itself: a ``--predictor`` may not take them
_RESERVED = ("epg_mgcn", "cv", "keep", "oracle", "true", "decisions")  # "decisions": a count beside them in summaries


def _extra_predictors(specs: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """``--predictor NAME=CKPT`` (repeatable): (name, checkpoint) pairs, or one clear error. The
    checkpoints are checked when they load (`_predictors`)."""
    import re

    out: list[tuple[str, str]] = []
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not re.fullmatch(r"[a-z][a-z0-9_]*", name) or not path:
            raise UserError(f"--predictor: NAME=CHECKPOINT with a lower-case NAME (letters, digits, _), got {spec!r}")
        if name in _RESERVED or name in dict(out):
            raise UserError(f"--predictor: the name {name!r} is taken (reserved: {', '.join(_RESERVED)})")
        if path != "default" and not Path(path).is_file():
            raise UserError(f"--predictor {name}: {path}: no such checkpoint file")
        out.append((name, path))
    return tuple(out)


def _selector_list(selectors: str, extra: tuple[tuple[str, str], ...]) -> tuple[str, ...]:
    """``--selectors``: distinct names among keep, oracle and the predictors', or one clear error."""
    allowed = ("epg_mgcn", "cv", "keep", "oracle", *(n for n, _ in extra))
    names = tuple(x.strip() for x in selectors.split(",") if x.strip())
    bad = [n for n in names if n not in allowed]
    if not names or bad or len(set(names)) != len(names):
        raise UserError(f"--selectors: distinct names among {', '.join(allowed)}, got {selectors!r}")
    return names


def _loop_options(f):
    """``--predictor`` and ``--selectors``, shared by `run` and `seeds`."""
    f = click.option("--selectors", default="epg_mgcn,cv,keep,oracle", show_default=True,
                     help="who chooses the plans, each in its own closed loop on one tree of branches: "
                          "keep, oracle, or a predictor's name")(f)
    return click.option("--predictor", "extra", multiple=True, metavar="NAME=CKPT",
                        help="another checkpoint, judged at the same states as the others (its "
                             "counterfactual and plan-effect errors in summary.json); repeatable; "
                             "name it in --selectors to let it choose too")(f)


def _closed_loop_to(out_dir: Path, file: str, sc, seed: int, planner, predictors, workers: int | None,
                    desc: str, selectors: tuple[str, ...] | None = None):
    """One closed loop (every selector) with a progress bar; its summary.json and decisions.csv
    written to ``out_dir``. Returns (RunResult, summary dict)."""
    from tqdm import tqdm

    from epgsim import report as R
    from epgsim.loop import SELECTORS, closed_loop

    t0 = time.perf_counter()
    bar = tqdm(total=sc.duration_s, unit="sim-s", desc=desc, disable=not sys.stderr.isatty(), leave=False)
    result = closed_loop(sc, seed, planner, sc.planner or "library", predictors, selectors or SELECTORS,
                         progress=bar.update,
                         workers=workers)
    bar.close()
    if not result.decisions:
        raise UserError(f"{file}: duration_s too short for a decision (needs at least 8 s)")
    summ = R.summary(result, sc.name, seed, time.perf_counter() - t0)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "summary.json", summ)
    R.write_decisions_csv(result.decisions, out_dir / "decisions.csv")
    return result, summ


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), default=None, help="default: results/runs/<scenario>-<time>/")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None)
@click.option("--seconds", type=click.FloatRange(5, 3600), default=None, help="overrides the scenario's duration")
@click.option("--workers", type=click.IntRange(1, 64), default=None,
              help="simulation jobs (groups of branches) at once (default: one per core, at most 4; "
                   "the result does not depend on it)")
@_loop_options
def run(file: str, out: str | None, seed: int | None, seconds: float | None, workers: int | None,
        extra: tuple[str, ...], selectors: str) -> int:
    """The closed loop: at every decision, predict all candidate plans in one batch, branch the
    simulator to play each for real, score them, let each selector pick; compare selectors."""
    from epgsim import report as R
    from planners.base import load_planner

    extra_p = _extra_predictors(extra)
    sel = _selector_list(selectors, extra_p)
    sc = load_scenario(file, overrides={"duration_s": seconds} if seconds else None)
    seed = sc.seed if seed is None else seed
    out_dir = Path(out) if out else Path(sc.output.dir) / f"{sc.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    planner = load_planner(sc.planner, sc)
    result, summ = _closed_loop_to(out_dir, file, sc, seed, planner, _predictor_loader(sc, extra_p), workers, "run",
                                   sel)
    wall = summ["wall_s"]
    typical = R.typical_decision(result.decisions)
    R.what_if_figure(typical, out_dir / "what_if.png")
    R.error_horizon_figure(result.decisions, out_dir / "error_vs_horizon.png")
    R.safety_timeline_figure(result, out_dir / "safety_timeline.png")
    click.echo(R.plans_table(typical))
    click.echo("")
    click.echo(R.selectors_table(summ["selectors"]))
    click.echo(R.regret_all_states_table(summ["regret_all_states"]))
    click.echo("")
    for name, c in summ["counterfactual"].items():
        click.echo(f"counterfactual {name:<9} ADE {c['ade']:.2f} m  FDE {c['fde']:.2f} m  plan-effect error "
                   f"{c['plan_effect_error']:.2f} m (true effect {c['true_plan_effect']:.2f} m; behind the ego "
                   f"{c['plan_effect_error_behind']:.2f} of {c['true_plan_effect_behind']:.2f} m)")
    click.echo(R.counterfactual_by_plan_table(summ["counterfactual"]))
    click.echo(f"{len(result.decisions)} decisions in {wall:.1f} s wall; largest ego path deviation "
               f"{summ['ego_path_max_deviation_m']:.2e} m; wrote {out_dir}")
    return 0


def _seed_list(seeds: str) -> list[int]:
    """``--seeds``: distinct comma-separated integers, or one clear error."""
    try:
        seed_list = [int(x) for x in seeds.split(",") if x.strip()]
    except ValueError:
        raise UserError(f"--seeds: comma-separated integers, got {seeds!r}") from None
    if not seed_list or any(not 0 <= x < 2**31 for x in seed_list) or len(set(seed_list)) != len(seed_list):
        raise UserError(f"--seeds: distinct integers in [0, 2^31), got {seeds!r}")
    return seed_list


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--seeds", required=True, help="comma-separated seeds, e.g. 101,102,103")
@click.option("--out", type=click.Path(file_okay=False), required=True)
@click.option("--seconds", type=click.FloatRange(5, 3600), default=None, help="overrides the scenario's duration")
@click.option("--workers", type=click.IntRange(1, 64), default=None,
              help="simulation jobs (groups of branches) at once (default: one per core, at most 4)")
@_loop_options
def seeds(file: str, seeds: str, out: str, seconds: float | None, workers: int | None,
          extra: tuple[str, ...], selectors: str) -> int:
    """The closed loop of `epgsim run` on several seeds: per seed summary.json and decisions.csv
    in OUT/seed-<n>/, and OUT/selectors.json with the selector outcomes over all of them."""
    from epgsim import report as R
    from planners.base import load_planner

    seed_list = _seed_list(seeds)
    extra_p = _extra_predictors(extra)
    sel = _selector_list(selectors, extra_p)
    sc = load_scenario(file, overrides={"duration_s": seconds} if seconds else None)
    planner = load_planner(sc.planner, sc)
    predictors = _predictor_loader(sc, extra_p)
    out_dir = Path(out)
    summaries = []
    for seed in seed_list:
        _, summ = _closed_loop_to(out_dir / f"seed-{seed}", file, sc, seed, planner, predictors, workers, f"seed {seed}",
                                  sel)
        summaries.append(summ)
        click.echo(f"seed {seed}: {summ['decisions']} decisions in {summ['wall_s']:.1f} s")
    agg = R.aggregate_summaries(summaries)
    agg["scenario"] = sc.name
    write_json(out_dir / "selectors.json", agg)
    click.echo("")
    click.echo(f"over {len(seed_list)} seeds ({', '.join(map(str, seed_list))}):")
    click.echo(R.selectors_table(agg["selectors"]))
    click.echo(R.regret_all_states_table(agg["regret_all_states"]))
    click.echo("")
    click.echo(R.counterfactual_table(agg["counterfactual"]))
    click.echo(f"wrote {out_dir / 'selectors.json'}")
    return 0


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--at", "at_s", type=click.FloatRange(3.0, 3600), required=True, help="decision time [s] (>= 3 s of history)")
@click.option("--plans", default=None, help="comma-separated plan names (default: all of the scenario's)")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None)
@click.option("--out", type=click.Path(file_okay=False), default=None)
@click.option("--workers", type=click.IntRange(1, 64), default=None,
              help="simulation jobs at once (default: one per core, at most 4)")
def compare(file: str, at_s: float, plans: str | None, seed: int | None, out: str | None,
            workers: int | None) -> int:
    """The what-if at one moment: drive with `keep` until --at, then predict and play every plan."""
    from epgsim import report as R
    from epgsim.branching import make_runner
    from epgsim.loop import counterfactual_step, run_backend
    from epgsim.sim import KEEP, STEP_S
    from planners.base import load_planner

    sc = load_scenario(file)
    seed = sc.seed if seed is None else seed
    names = [p.strip() for p in plans.split(",")] if plans else None
    planner = load_planner(sc.planner, sc, names)
    if names and "keep" not in names:
        raise UserError("--plans: must include 'keep' (the reference for plan effects)")
    predictors = _predictors(sc)
    backend = run_backend(sc)
    runner = make_runner(workers, sc.backend)
    try:
        first = runner.reset(backend, seed)
        scenes = [first.result()]
        live = first.handle()  # SUMO: a live simulation in another process (`epgsim.branching.nodes`)
        n = round(at_s / STEP_S)
        if n:
            scenes.extend(runner.advance(live, [KEEP] * n).result())
        d = counterfactual_step(live, scenes, sc, planner, sc.planner or "library", predictors, runner=runner)
    finally:
        runner.close()
        backend.close()
    out_dir = Path(out) if out else _default_out(sc, "compare")
    R.what_if_figure(d, out_dir / "what_if.png")
    R.write_decisions_csv([d], out_dir / "plans.csv")
    click.echo(R.plans_table(d))
    click.echo(f"wrote {out_dir}/what_if.png, plans.csv")
    return 0


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--seconds", type=click.FloatRange(0.2, 3600), default=None, help="simulated time [s] (default: the scenario's duration)")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None, help="overrides the scenario's seed")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="output directory")
def simulate(file: str, seconds: float | None, seed: int | None, out: str | None) -> int:
    """Run FILE with the ego keeping its lane and speed; write NGSIM CSV tracks and a figure."""
    from epgsim.data.ngsim import write_ngsim_csv
    from epgsim.plots import time_space_diagram
    from epgsim.simulate import SURROUNDINGS_M, run_keep

    sc = load_scenario(file)
    seed = sc.seed if seed is None else seed
    seconds = sc.duration_s if seconds is None else seconds
    out_dir = Path(out) if out else _default_out(sc, "simulate")
    t0 = time.perf_counter()
    res = run_keep(sc, seconds, seed, progress=sys.stderr.isatty())
    wall = time.perf_counter() - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    w = sc.road.lane_width_m
    write_ngsim_csv(res.tracks, out_dir / "tracks.csv", road_width_m=sc.road.lanes * w, n_lanes=sc.road.lanes, lane_width_m=w)
    time_space_diagram(res.tracks, out_dir / "time_space.png", sc.road.lanes + (sc.road.ramp is not None), f"{sc.name} (seed {seed})")
    summary = {
        "scenario": sc.name, "backend": sc.backend, "seed": seed, "seconds": seconds, "wall_s": round(wall, 3),
        "vehicles": res.tracks.n_vehicles, "vehicles_per_class": res.class_counts,
        "collisions": res.collisions, "teleports": res.teleports,
        "surroundings_m": SURROUNDINGS_M, "vehicles_in_surroundings_median": res.surroundings_median,
    }
    write_json(out_dir / "summary.json", summary)
    n = max(res.tracks.n_vehicles, 1)
    click.echo(f"{sc.name}: {seconds:g} s simulated on {sc.backend} in {wall:.1f} s wall")
    click.echo(f"{'class':<12}{'vehicles':>9}{'share':>8}")
    for name, k in res.class_counts.items():
        click.echo(f"{name:<12}{k:>9}{k / n:>8.1%}")
    click.echo(f"collisions {res.collisions}   teleports {res.teleports}   "
               f"median vehicles within +/-{SURROUNDINGS_M:g} m of the ego: {res.surroundings_median:g}")
    click.echo(f"wrote {out_dir}/tracks.csv, time_space.png, summary.json")
    return 0


@cli.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="dataset directory (shards + manifest.json)")
@click.option("--episodes", type=click.IntRange(1, 100000), default=10, show_default=True)
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None, help="base seed (default: the scenario's)")
@click.option("--workers", type=click.IntRange(1, 512), default=1, show_default=True)
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--ray-address", default=None, help="address of a running Ray cluster (default: a local instance)")
@click.option("--duration", type=click.FloatRange(10, 3600), default=None, help="seconds per episode (default: the scenario's duration)")
def generate(file, out, episodes, seed, workers, executor, ray_address, duration) -> int:
    """Generate NGSIM-like training windows from FILE: episodes with drawn ego plans and
    counterfactual branches, sharded, resumable, the same content hash for any worker count."""
    from epgsim.data.generate import generate as run

    sc = load_scenario(file, overrides={"duration_s": duration} if duration else None)
    seed = sc.seed if seed is None else seed
    m = run(sc, file, out, episodes, seed, workers=workers, executor=executor, ray_address=ray_address,
            progress=sys.stderr.isatty())
    kinds = m["counts"]["windows_by_kind"]
    click.echo(f"{m['total_windows']} windows from {episodes - len(m['failed'])}/{episodes} episodes "
               f"in {m['wall_s']:.1f} s ({m['windows_per_s'] or 0:.1f} windows/s); kinds {kinds}")
    click.echo(f"content_hash {m['content_hash']}")
    if m["failed"]:
        click.echo(f"{len(m['failed'])} episodes failed (listed in {out}/manifest.json); rerun to retry them", err=True)
    click.echo(f"wrote {out}/manifest.json")
    return 0


@cli.command()
@click.option("--data", required=True, type=click.Path(exists=True), help="generated dataset directory or NGSIM CSV")
@click.option("--config", "config_file", type=click.Path(dir_okay=False, exists=True), default=None, help="training config YAML")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="checkpoint to write")
@click.option("--model", default=None, help="epg_mgcn | epg_mgcn_plan_decoder | epg_mgcn_plan_kind | no_plan | vlstm | "
              "A1..A6 (overrides the config; model settings such as lateral_scale go in --config)")
@click.option("--epochs", type=int, default=None, help="overrides the config")
@click.option("--max-windows", type=int, default=None, help="deterministic subsample of the data")
@click.option("--seed", type=int, default=None)
@click.option("--resume", is_flag=True, help="continue from OUT and OUT.state")
@click.option("--init", "init_ckpt", default=None, help="start from this checkpoint's weights (fine-tuning)")
def train(data, config_file, out, model, epochs, max_windows, seed, resume, init_ckpt) -> int:
    """Train a predictor (Adam, step decay, validation split by episode, early stopping)."""
    from epgsim.predict.train import load_train_config, train as run

    cfg = load_train_config(config_file, model=model, epochs=epochs, max_windows=max_windows, seed=seed)
    meta = run(cfg, data, out, resume=resume, progress=sys.stderr.isatty(), log=click.echo, init=init_ckpt)
    click.echo(f"best validation ADE {meta['val']['ade']:.3f} m on {meta['data']['val_windows']} windows; wrote {out}")
    return 0


@cli.command("eval")
@click.option("--checkpoint", "checkpoints", multiple=True, default=("default",), show_default=True,
              help="checkpoint path or 'default'; repeat to compare several (NAME=PATH names a row)")
@click.option("--data", required=True, type=click.Path(exists=True), help="generated dataset directory or NGSIM CSV")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default=None)
@click.option("--plots", type=click.Path(file_okay=False), default=None, help="directory for the error-versus-horizon PNG")
@click.option("--max-windows", type=int, default=None, help="deterministic subsample of the data")
def eval_cmd(checkpoints, data, json_out, plots, max_windows) -> int:
    """ADE, FDE and RMSE at 1-5 s of the checkpoint(s) and constant velocity, side by side."""
    from epgsim.data.dataset import open_windows
    from epgsim.predict.evaluation import cv_predictor, evaluate, format_table, plot_error_vs_horizon, torch_predictor
    from epgsim.predict import checkpoint as ck
    from epgsim.predict.train import subsample

    predictors = {"cv": cv_predictor()}
    for spec in checkpoints:
        name, _, path = spec.rpartition("=")
        try:
            model, _cfg, extra = ck.load(ck.resolve(path))
        except ck.CheckpointError as e:
            raise UserError(str(e)) from None
        predictors[name or extra.get("model_name", Path(path).stem)] = torch_predictor(model)
    windows = subsample(open_windows(data), max_windows, 0)
    if not windows:
        raise UserError(f"{data}: no windows")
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


def _reference_windows(path: str):
    from epgsim.data.dataset import open_windows

    return open_windows(path)


@cli.command()
@click.argument("data", type=click.Path(exists=True))
@click.option("--reference", required=True, type=click.Path(exists=True), help="real NGSIM CSV file or directory")
@click.option("--out", type=click.Path(file_okay=False), default="results/realism", show_default=True)
@click.option("--episodes", type=click.IntRange(1, 100), default=3, show_default=True, help="runs when DATA is a scenario")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None, help="first seed when DATA is a scenario")
@click.option("--compare-untuned", is_flag=True, help="DATA is a scenario: also measure its untuned default")
def realism(data: str, reference: str, out: str, episodes: int, seed: int | None, compare_untuned: bool) -> int:
    """Compare synthetic traffic (DATA: a scenario file, a generated dataset or NGSIM CSV) with
    real NGSIM traffic: Wasserstein distances and constant-velocity predictability."""
    from epgsim import realism as R

    real_w = _reference_windows(reference)
    real = R.traffic_samples(real_w, lane_width_m=3.6576)
    out_dir = Path(out)
    runs: dict[str, list] = {}
    lane_width = 3.7
    if data.endswith((".yaml", ".yml")):
        sc = load_scenario(data)
        seed = sc.seed if seed is None else seed
        lane_width = sc.road.lane_width_m
        runs["tuned" if compare_untuned else sc.name] = R.scenario_windows(sc, episodes, seed, progress=sys.stderr.isatty())
        if compare_untuned:
            runs["untuned"] = R.scenario_windows(R.untuned(sc), episodes, seed, progress=sys.stderr.isatty())
    else:
        if compare_untuned:
            raise UserError("--compare-untuned needs DATA to be a scenario file")
        runs[Path(data).name] = _reference_windows(data)
    reports = {}
    for label, windows in runs.items():
        if not windows:
            raise UserError(f"{data}: no windows to compare")
        syn = R.traffic_samples(windows, lane_width_m=lane_width)
        rep = R.compare(syn, real)
        rep.update({"data": data, "reference": reference, "label": label, "windows": {"synthetic": len(windows), "real": len(real_w)}})
        reports[label] = rep
        sub = out_dir if len(runs) == 1 or label == "tuned" else out_dir / label
        write_json(sub / "realism.json", rep)
        R.plot_distributions(syn, real, sub / "realism.png", f"{label} vs real NGSIM US-101")
    click.echo(R.format_table(reports))
    if len(reports) > 1:
        (out_dir / "realism.md").write_text(R.format_table(reports, markdown=True) + "\n")
    click.echo(f"wrote {out_dir}")
    return 0


@cli.group()
def bench() -> None:
    """Benchmarks; each writes JSON (see README)."""


@bench.command("sim")
@click.option("--quick", is_flag=True, help="a short run (under 40 s)")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default="results/bench/sim.json", show_default=True)
def bench_sim(quick: bool, json_out: str) -> int:
    """Simulated seconds per wall second: epgsim's loop against the bare simulator loop."""
    from epgsim.bench import bench_sim as run

    result = run(quick=quick, log=click.echo)
    write_json(json_out, result)
    click.echo(f"wrote {json_out}")
    return 0


@bench.command("generate")
@click.option("--quick", is_flag=True, help="fewer and shorter episodes")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default="results/bench/generate.json", show_default=True)
def bench_generate(quick: bool, json_out: str) -> int:
    """Windows per wall second with 1 and 2 workers; generation against the bare simulator."""
    from epgsim.bench import bench_generate as run

    result = run(quick=quick, log=click.echo)
    write_json(json_out, result)
    click.echo(f"wrote {json_out}")
    return 0


@bench.command("run")
@click.argument("file", type=click.Path(dir_okay=False), default="scenarios/us101_onramp.yaml")
@click.option("--repeats", type=click.IntRange(1, 20), default=3, show_default=True)
@click.option("--workers", type=click.IntRange(1, 64), default=None, help="passed to epgsim run")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default="results/bench/run.json", show_default=True)
def bench_run(file: str, repeats: int, workers: int | None, json_out: str) -> int:
    """Wall time of the whole `epgsim run FILE` command, median of several fresh runs."""
    from epgsim.bench import bench_run as run
    from epgsim.bench import cpu_ticks, steal_fraction

    load_scenario(file)  # a bad file: one clear error before anything runs
    before = cpu_ticks()
    result = run(file, repeats=repeats, workers=workers, log=click.echo)
    result["host_cpu_steal_fraction"] = steal_fraction(before, cpu_ticks())
    click.echo(f"median {result['median_wall_s']:.1f} s wall for {result['duration_s']:.0f} s of scenario; "
               f"identical summaries: {result['identical_summaries']}")
    write_json(json_out, result)
    click.echo(f"wrote {json_out}")
    return 0


@bench.command("tail")
@click.argument("file", type=click.Path(dir_okay=False), default="scenarios/us101_onramp.yaml")
@click.option("--seeds", default="101,102", show_default=True, help="comma-separated")
@click.option("--every", "every_s", type=click.FloatRange(0.2, 60), default=2.0, show_default=True,
              help="seconds between the compared decisions")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default="results/bench/branch_tail.json", show_default=True)
def bench_tail(file: str, seeds: str, every_s: float, json_out: str) -> int:
    """What narrowing the counterfactual branches' tails changes in the truth, and saves."""
    from epgsim.bench import bench_branch_tail as run

    load_scenario(file)  # a bad file: one clear error before anything runs
    result = run(file, _seed_list(seeds), every_s, log=click.echo)
    click.echo(f"{result['decisions']} decisions: narrowed {result['median_ms_narrowed']:.0f} ms against "
               f"{result['median_ms_full']:.0f} ms in full; neighbours moved {result['neighbour_deviation_after_narrowing_mean_m']} m "
               f"on average; plan effect {result['plan_effect_deviation_mean_m']} of {result['true_plan_effect_mean_m']} m; "
               f"oracle's choice the same at {100 * result['oracle_choice_same_fraction']:.0f}%")
    write_json(json_out, result)
    click.echo(f"wrote {json_out}")
    return 0


@bench.command("noise")
@click.argument("file", type=click.Path(dir_okay=False), default="scenarios/us101_onramp.yaml")
@click.option("--seeds", default="101,102,103", show_default=True, help="comma-separated")
@click.option("--every", "every_s", type=click.FloatRange(0.2, 60), default=5.0, show_default=True,
              help="seconds between the compared decisions")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default="results/bench/plan_effect_noise.json",
              show_default=True)
def bench_noise(file: str, seeds: str, every_s: float, json_out: str) -> int:
    """How much of the true plan effect another draw of the drivers' noise moves."""
    from epgsim.bench import bench_noise as run

    load_scenario(file)  # a bad file: one clear error before anything runs
    result = run(file, _seed_list(seeds), every_s, log=click.echo)
    click.echo(f"{result['decisions']} decisions: true plan effect behind the ego {result['true_plan_effect_behind_mean_m']} m; "
               f"another noise draw moves it by {result['plan_effect_moved_by_noise_behind_mean_m']} m "
               f"({result['plan_effect_moved_by_noise_behind_share']} of it) and the keep future by "
               f"{result['keep_moved_by_noise_behind_mean_m']} m")
    write_json(json_out, result)
    click.echo(f"wrote {json_out}")
    return 0


@bench.command("reload")
@click.argument("file", type=click.Path(dir_okay=False), default="scenarios/us101_onramp.yaml")
@click.option("--seeds", default="101,102", show_default=True, help="comma-separated")
@click.option("--seconds", type=click.FloatRange(1, 600), default=30.0, show_default=True)
@click.option("--every", "every_s", type=click.FloatRange(0.2, 600), default=1.0, show_default=True,
              help="seconds between two reloads (1: the closed loop's decisions; 5: the data generator's)")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default="results/bench/reload_lane_changes.json",
              show_default=True)
def bench_reload(file: str, seeds: str, seconds: float, every_s: float, json_out: str) -> int:
    """Lane changes of the traffic played uninterrupted and with a state reload every --every s."""
    from epgsim.bench import bench_reload as run

    load_scenario(file)  # a bad file: one clear error before anything runs
    result = run(file, _seed_list(seeds), seconds, every_s, log=click.echo)
    click.echo(f"lane switches: {result['uninterrupted']['lane_switches']} uninterrupted, "
               f"{result['reloaded']['lane_switches']} with reloads; lateral moves over 0.3 m per step: "
               f"{result['uninterrupted']['lateral_moves_over_0_3_m']} and {result['reloaded']['lateral_moves_over_0_3_m']}")
    write_json(json_out, result)
    click.echo(f"wrote {json_out}")
    return 0


@bench.command("predict")
@click.option("--checkpoint", default="default", show_default=True)
@click.option("--calls", type=click.IntRange(5, 10000), default=60, show_default=True)
@click.option("--repeats", type=click.IntRange(1, 20), default=5, show_default=True,
              help="whole grids measured one after the other; ms = the median of the runs' medians")
@click.option("--json", "json_out", type=click.Path(dir_okay=False), default="results/bench/predict.json", show_default=True)
def bench_predict(checkpoint: str, calls: int, repeats: int, json_out: str) -> int:
    """Milliseconds per predictor call, K = 1, 3, 5, 10 plans for N = 10, 30, 60 agents."""
    from epgsim.bench import cpu_ticks, steal_fraction
    from epgsim.predict.bench import bench_predict as run

    before = cpu_ticks()
    result = run(checkpoint, calls=calls, repeats=repeats)
    result["host_cpu_steal_fraction"] = steal_fraction(before, cpu_ticks())
    for n, row in result["ms"].items():
        click.echo(f"N={n:>3}: " + "  ".join(f"K={k} {v:6.2f} ms" for k, v in row.items()))
    c = result["predictor_call_n30_k5"]
    click.echo(f"N= 30, K=5, the whole predictor call (numpy in and out): {c['call_ms']:.2f} ms "
               f"(its forward alone {c['forward_ms']:.2f} ms, in the same loop)")
    if result["host_cpu_steal_fraction"]:
        click.echo(f"the host took {100 * result['host_cpu_steal_fraction']:.0f}% of the CPU time meanwhile (steal)")
    write_json(json_out, result)
    click.echo(f"wrote {json_out}")
    return 0


def main(argv: list[str] | None = None) -> None:
    try:
        rc = cli.main(args=argv, prog_name="epgsim", standalone_mode=False)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    except click.ClickException as e:
        e.show()
        sys.exit(2)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except ScenarioError as e:
        for line in e.errors:
            click.echo(f"error: {e.path}: {line}", err=True)
        sys.exit(2)
    except UserError as e:
        click.echo(f"error: {e}", err=True)
        sys.exit(2)
    sys.exit(rc if isinstance(rc, int) else 0)


if __name__ == "__main__":
    main()
