"""Branching a simulation: the runners that play counterfactual branches.

- `runner`: `BranchRunner`, which plays each branch where it is (highway-env's deep copies,
  or SUMO in one process), and the runner interface every runner has;
- `nodes`: `NodeRunner`, live SUMO simulations in node processes that branch by ``fork``
  (`epgsim run` and `epgsim compare` on SUMO: nothing is ever reloaded);
- `processes`: `ProcessBranchRunner`, SUMO branches in worker processes that reload saved
  states (benchmarks and tests of the reload world, and where ``fork`` is not available);
- `copies`: `ForkedCopyRunner`, the copies of an in-memory backend (highway-env) played in
  forked children, several at once;
- `forking`: running a function in a forked copy of the process.
"""

from __future__ import annotations

import os

from epgsim.branching import copies, nodes
from epgsim.branching.processes import ProcessBranchRunner
from epgsim.branching.runner import BranchRunner, Pending, World, play, snapshot

__all__ = ["BranchRunner", "Pending", "ProcessBranchRunner", "World", "make_runner", "play", "snapshot"]


def make_runner(workers: int | None, forks_live: bool) -> BranchRunner:
    """The runner of the closed loop for a backend with `Backend.forks_live` as given. Such a
    backend (SUMO): live simulations that branch by fork (`epgsim.branching.nodes.NodeRunner`,
    Linux), ``workers`` jobs at once (None: one per CPU core, at most 4); where that is not
    available, reloads of saved states (which restart the other vehicles' lane changes under
    way, see `epgsim.branching.nodes`) in ``workers`` processes (1: in this process). Other
    backends (highway-env's deep copies): the branches of a decision in up to ``workers``
    forked children (`epgsim.branching.copies.ForkedCopyRunner`; 1: in this process)."""
    if workers is None:
        workers = min(4, os.cpu_count() or 1)
    if not forks_live:
        return copies.ForkedCopyRunner(workers) if workers >= 2 and copies.supported() else BranchRunner()
    if nodes.supported():
        return nodes.NodeRunner(workers)
    return ProcessBranchRunner(workers) if workers >= 2 else BranchRunner()
