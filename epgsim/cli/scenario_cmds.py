"""`epgsim validate` and `epgsim simulate`: check scenario files, and play one with the ego keeping."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from epgsim.atomic import check_writable_dir, write_json
from epgsim.cli.common import FiniteRange, _default_out, load_scenario_noted
from epgsim.scenario import ScenarioError, load_scenario


def usable(sc) -> list[str]:
    """What a valid scenario names but cannot be used, as ``field: message`` lines: a planner
    that does not import or construct (`planners.base.load_planner`: this runs its code), a
    checkpoint that does not load."""
    from epgsim.errors import UserError
    from planners.base import load_planner

    errs = []
    if sc.planner is not None:
        try:
            load_planner(sc.planner, sc)
        except UserError as e:
            errs.append(str(e))
    if sc.predictor.checkpoint != "default":
        from epgsim.predict import checkpoint as ck

        try:
            ck.load(ck.resolve(sc.predictor.checkpoint))
        except ck.CheckpointError as e:
            errs.append(f"predictor.checkpoint: {e}")
    return errs


@click.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
def validate(files: tuple[str, ...]) -> int:
    """Check scenario FILES: `ok` per file, or every error with its field path. Also imports the
    planner a file names (which runs its code) and loads the checkpoint it names."""
    bad = False
    for f in files:
        notes: tuple[str, ...] = ()
        try:
            sc = load_scenario(f)
            errors, notes = usable(sc), sc.notes
        except ScenarioError as e:
            errors = e.errors
        for line in errors:
            click.echo(f"{f}: {line}", err=True)
        if errors:
            bad = True
        else:
            for line in notes:
                click.echo(f"{f}: note: {line}")
            click.echo(f"{f}: ok")
    return 2 if bad else 0


@click.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--seconds", type=FiniteRange(0.2, 3600), default=None, help="simulated time [s] (default: the scenario's duration)")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None, help="overrides the scenario's seed")
@click.option("--out", type=click.Path(file_okay=False), default=None, help="output directory")
def simulate(file: str, seconds: float | None, seed: int | None, out: str | None) -> int:
    """Run FILE with the ego keeping its lane and speed; write NGSIM CSV tracks and a figure."""
    import numpy as np

    from epgsim.closedloop.report import road_end_warning
    from epgsim.data.ngsim import write_ngsim_csv
    from epgsim.evaluate.safety import first_time_beyond
    from epgsim.plots import time_space_diagram
    from epgsim.simulate import SURROUNDINGS_M, run_keep

    sc = load_scenario_noted(file)
    seed = sc.seed if seed is None else seed
    seconds = sc.duration_s if seconds is None else seconds
    out_dir = check_writable_dir(Path(out) if out else _default_out(sc, "simulate"))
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
    e = int(np.flatnonzero(res.tracks.ids == res.tracks.ego_id)[0])
    ego_x = np.where(res.tracks.valid[:, e], res.tracks.xy[:, e, 0], -np.inf)
    warning = road_end_warning({"keep": first_time_beyond(ego_x, res.tracks.t, sc.road.length_m)}, sc.road.length_m)
    if warning:
        click.echo(warning, err=True)
    click.echo(f"wrote {out_dir}/tracks.csv, time_space.png, summary.json")
    return 0


COMMANDS = (validate, simulate)
