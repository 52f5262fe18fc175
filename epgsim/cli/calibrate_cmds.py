"""`epgsim calibrate`: a scenario's driver behaviour fitted to real NGSIM trajectories (`epgsim.calibrate`)."""

from __future__ import annotations

from pathlib import Path

import click

from epgsim.atomic import check_writable_dir, write_json, write_text
from epgsim.cli.common import FiniteRange, load_scenario_noted
from epgsim.errors import UserError


def _split(reference: Path) -> tuple[list[Path], list[Path]]:
    """(calibration files, judging files): a directory's distinct files alternately (as
    `epgsim.predict.matrix.judging_files`: the judging half starts with the second); one file:
    it calibrates and nothing judges."""
    from epgsim.predict.matrix import judging_files

    if reference.is_file():
        return [reference], []
    judging = judging_files(reference)
    import hashlib

    seen, calib = set(), []
    for f in sorted(reference.glob("*.csv")):
        h = hashlib.sha256(f.read_bytes()).hexdigest()
        if h not in seen and f not in judging:
            calib.append(f)
        seen.add(h)
    if not calib:
        raise UserError(f"{reference}: no NGSIM CSV files")
    return calib, judging


def _samples(files: list[Path]) -> dict:
    from epgsim import realism as R
    from epgsim.calibrate import NGSIM_LANE_WIDTH_M
    from epgsim.data.dataset import _open_ngsim

    windows = _open_ngsim(files, 1, None)
    if not windows:
        raise UserError(f"{files[0].parent}: no full window in the reference files")
    return R.traffic_samples(windows, NGSIM_LANE_WIDTH_M)


@click.command()
@click.option("--scenario", "scenario_file", required=True, type=click.Path(dir_okay=False, exists=True),
              help="the scenario whose traffic.behaviour is fitted")
@click.option("--reference", required=True, type=click.Path(exists=True),
              help="real NGSIM CSV: a directory (its distinct files alternately calibrate and judge) or one file")
@click.option("--trials", type=click.IntRange(1, 10000), default=30, show_default=True)
@click.option("--episodes", type=click.IntRange(1, 100), default=1, show_default=True,
              help="simulated runs per trial (the same seeds in every trial)")
@click.option("--seconds", type=FiniteRange(10, 3600), default=None, help="each run's duration (default: the scenario's)")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=0, show_default=True,
              help="the runs' first seed and the sampler's seed")
@click.option("--params", default=None, help="comma-separated parameters to fit (default: all of epgsim.calibrate.PARAMETERS)")
@click.option("--out", type=click.Path(file_okay=False), default="results/calibration", show_default=True)
def calibrate(scenario_file, reference, trials, episodes, seconds, seed, params, out) -> int:
    """Fit the drivers' behaviour (car following, lane changes, their spread) of a scenario to
    real trajectories: writes OUT/behaviour.yaml (the calibrated traffic.behaviour block),
    OUT/calibration.json and OUT/calibration.md (realism before and after, on the part of the
    reference used and on the part kept for judging)."""
    import yaml

    from epgsim import calibrate as C

    out_dir = check_writable_dir(out)
    sc = load_scenario_noted(scenario_file, overrides={"duration_s": seconds} if seconds else None)
    names = tuple(p.strip() for p in params.split(",") if p.strip()) if params else tuple(C.PARAMETERS)
    unknown = [p for p in names if p not in C.PARAMETERS]
    if unknown:
        raise UserError(f"--params: unknown {', '.join(unknown)}; known: {', '.join(C.PARAMETERS)}")
    calib_files, judging_files = _split(Path(reference))
    click.echo(f"reference: {len(calib_files)} files calibrate, {len(judging_files)} judge")
    result = C.calibrate(sc, _samples(calib_files), _samples(judging_files) if judging_files else None, trials,
                         episodes, seed, names, log=click.echo)
    behaviour = {**sc.traffic.behaviour.model_dump(mode="json"), **result.best}
    write_text(out_dir / "behaviour.yaml", "# epgsim calibrate: the traffic.behaviour block\n"
               + yaml.safe_dump({"traffic": {"behaviour": behaviour}}, sort_keys=False))
    write_json(out_dir / "calibration.json", {
        "scenario": scenario_file, "reference": reference, "calibration_files": [f.name for f in calib_files],
        "judging_files": [f.name for f in judging_files], "trials": result.trials, "best": result.best,
        "best_objective": result.best_objective, "episodes": episodes, "seed": seed, "reports": result.reports})
    md = [f"# Calibration of {sc.name} against {reference}", "",
          f"`epgsim calibrate --scenario {scenario_file} --reference {reference} --trials {trials} --episodes {episodes}"
          + (f" --seconds {seconds:g}" if seconds else "") + f" --seed {seed} --out {out}`", "",
          f"Best J {result.best_objective:.3f} of {trials} trials; calibrated: "
          + ", ".join(f"{k} {v:g}" for k, v in result.best.items()), "", *C.summary_rows(result.reports)]
    write_text(out_dir / "calibration.md", "\n".join(md) + "\n")
    click.echo("\n".join(C.summary_rows(result.reports)))
    click.echo(f"wrote {out_dir}/behaviour.yaml, calibration.json, calibration.md")
    return 0


COMMANDS = (calibrate,)
