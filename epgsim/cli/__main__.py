"""``python -m epgsim.cli``: the `epgsim` command line (`epgsim.cli.main`)."""

from epgsim.cli import main

main()
