"""`epgsim export`: a scenario as plain SUMO files that ``sumo-gui -c DIR/<name>.sumocfg`` opens;
and the output folder check that `epgsim run --export-sumo` shares."""

from __future__ import annotations

from pathlib import Path

import click

from epgsim.atomic import check_writable_dir
from epgsim.cli.common import load_scenario_noted
from epgsim.errors import UserError


def export_dir(path: str, overwrite: bool, option: str) -> Path:
    """``path`` as the folder of an export: writable, and empty unless ``overwrite`` (then the
    export's files replace those of the same name; other files stay)."""
    p = check_writable_dir(path)
    if p.is_dir() and any(p.iterdir()) and not overwrite:
        hint = "; --overwrite writes into it anyway" if option == "--out" else ""
        raise UserError(f"{option} {p}: not empty (an export goes into an empty folder{hint})")
    return p


def export_to(sc, folder: Path, seed: int):
    """`epgsim.sim.sumo.export.export_scenario`, its failures as one message."""
    from epgsim.sim.sumo.export import export_scenario

    try:
        return export_scenario(sc, folder, seed)
    except (RuntimeError, ValueError, OSError) as e:
        raise UserError(f"export of {sc.name}: {e}") from None


@click.command()
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), required=True, help="the folder the SUMO files go into")
@click.option("--seed", type=click.IntRange(0, 2**31 - 1), default=None,
              help="the traffic's seed (default: the scenario's)")
@click.option("--overwrite", is_flag=True, help="write into a folder that is not empty")
def export(file: str, out: str, seed: int | None, overwrite: bool) -> int:
    """FILE as plain SUMO files in OUT: network, traffic, vehicle types, the ego (id `ego`,
    driving its keep plan) and OUT/<name>.sumocfg, for `sumo-gui -c OUT/<name>.sumocfg`."""
    sc = load_scenario_noted(file)
    seed = sc.seed if seed is None else seed
    folder = export_dir(out, overwrite, "--out")
    e = export_to(sc, folder, seed)
    for note in e.notes:
        click.echo(f"note: {note}", err=True)
    click.echo(f"wrote {folder}: {e.network}, {', '.join(e.routes)} (traffic, seed {seed}), {e.ego_routes} (the ego "
               f"'ego', keeping {e.ego_speed_mps:.2f} m/s from t = {e.ego_depart_s:g} s), {e.config}")
    click.echo(f"open it with: sumo-gui -c {folder / e.config}")
    return 0


COMMANDS = (export,)
