"""`epgsim report DIR`: the self-contained ``report.html`` of an output folder of `epgsim run`,
`epgsim seeds` or `epgsim compare`, rebuilt from its files (`epgsim.closedloop.html_report`)."""

from __future__ import annotations

import click


@click.command()
@click.argument("run_dir", metavar="DIR", type=click.Path(file_okay=False))
def report(run_dir: str) -> int:
    """Write DIR/report.html: the scenario, the selectors, the counterfactual errors, every figure
    and animation, and the decisions with links to their what-ifs; it opens from disk."""
    from epgsim.closedloop.html_report import write_report

    path = write_report(run_dir)
    click.echo(f"wrote {path}")
    return 0


COMMANDS = (report,)
