"""The `epgsim` command line. Bad input: one message naming the file and field, exit 2."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import click

from epgsim.errors import UserError
from epgsim.scenario import ScenarioError, load_scenario


def _default_out(scenario, what: str) -> Path:
    return Path(scenario.output.dir) / f"{scenario.name}-{what}-{time.strftime('%Y%m%d-%H%M%S')}"


def write_json(path: str | Path, payload: dict) -> Path:
    """Write JSON atomically (temporary file, then rename): an interrupted write loses nothing."""
    import os
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".json.tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(payload, f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(tmp, path)
    return path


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
