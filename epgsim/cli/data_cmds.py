"""`epgsim generate` and `epgsim realism`: training windows from a scenario, and synthetic traffic
against real NGSIM traffic."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from epgsim.atomic import check_writable_dir, write_json, write_text
from epgsim.cli.common import FiniteRange, load_scenario_noted
from epgsim.errors import UserError
from epgsim.scenario import load_scenario


@click.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="dataset directory (shards + manifest.json)")
@click.option("--episodes", type=click.IntRange(1, 100000), default=10, show_default=True)
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None, help="base seed (default: the scenario's)")
@click.option("--workers", type=click.IntRange(1, 512), default=1, show_default=True)
@click.option("--executor", type=click.Choice(["local", "ray"]), default="local", show_default=True)
@click.option("--ray-address", default=None, help="address of a running Ray cluster (default: a local instance)")
@click.option("--duration", type=FiniteRange(10, 3600), default=None, help="seconds per episode (default: the scenario's duration)")
@click.option("--overwrite", is_flag=True,
              help="replace a dataset of other settings in --out whole, or generate into a directory with other files "
                   "(only the dataset's own manifest and shards are removed)")
def generate(file, out, episodes, seed, workers, executor, ray_address, duration, overwrite) -> int:
    """Generate NGSIM-like training windows from FILE: episodes with drawn ego plans and
    counterfactual branches, sharded, resumable, the same content hash for any worker count.

    Rerun the same command to resume a killed run (more --episodes extend a dataset). An --out
    that holds a dataset of other settings (scenario, --seed, --duration) or more episodes, or
    other files, is refused unless --overwrite."""
    from epgsim.data.generate import generate as run

    sc = load_scenario_noted(file, overrides={"duration_s": duration} if duration else None)
    seed = sc.seed if seed is None else seed
    check_writable_dir(out)
    m = run(sc, file, out, episodes, seed, workers=workers, executor=executor, ray_address=ray_address,
            progress=sys.stderr.isatty(), overwrite=overwrite)
    kinds = m["counts"]["windows_by_kind"]
    click.echo(f"{m['total_windows']} windows from {episodes - len(m['failed'])}/{episodes} episodes "
               f"in {m['wall_s']:.1f} s ({m['windows_per_s'] or 0:.1f} windows/s); kinds {kinds}")
    click.echo(f"content_hash {m['content_hash']}")
    if m["failed"]:
        click.echo(f"{len(m['failed'])} episodes failed (listed in {out}/manifest.json); rerun to retry them", err=True)
    click.echo(f"wrote {out}/manifest.json")
    return 0


def _reference_windows(path: str):
    """The windows of DATA or of the reference, or one clear error when they hold nothing to
    compare (no full window, or no neighbour with a future): NaN distances are no answer."""
    from epgsim.data.dataset import open_windows
    from epgsim.data.windows import target_points

    windows = open_windows(path)
    if not windows:
        raise UserError(f"{path}: no full window (3 s of history and 5 s of future of one vehicle): too short")
    if target_points(windows) == 0:
        raise UserError(f"{path}: no neighbour with a future in its {len(windows)} windows: nothing to compare")
    return windows


@click.command()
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
    from epgsim.scenario import Road

    out_dir = check_writable_dir(out)
    real_w = _reference_windows(reference)
    real = R.traffic_samples(real_w, lane_width_m=3.6576)  # NGSIM's 12 ft lanes, as the real files measure them
    runs: dict[str, list] = {}
    lane_width = Road.model_fields["lane_width_m"].default  # datasets of the default road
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
        R.plot_distributions(syn, real, sub / "realism.png", synthetic_label=label,
                             reference_label=Path(reference).resolve().name)
    click.echo(R.format_table(reports))
    if len(reports) > 1:
        write_text(out_dir / "realism.md", R.format_table(reports, markdown=True) + "\n")
    click.echo(f"wrote {out_dir}")
    return 0


COMMANDS = (generate, realism)
