"""Benchmarks that write JSON under results/ (speed targets are measured here, not in tests):
`speed` (simulator, generation and `epgsim run` wall time; the host's CPU steal) and `branches`
(what the counterfactual branches' truth depends on). The `epgsim bench` commands are in
`epgsim.cli.bench_cmds`."""

from epgsim.bench.branches import _lateral_stats, bench_branch_tail, bench_noise, bench_reload
from epgsim.bench.speed import SCENARIO_DIR, bench_generate, bench_run, bench_sim, cpu_ticks, steal_fraction

__all__ = ["SCENARIO_DIR", "bench_branch_tail", "bench_generate", "bench_noise", "bench_reload", "bench_run",
           "bench_sim", "cpu_ticks", "steal_fraction", "_lateral_stats"]
