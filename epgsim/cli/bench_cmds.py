"""`epgsim bench`: the benchmarks. Each command has one shape, declared by `bench_command`: its
options and ``--json OUT`` (a default under results/bench/), a measurement from `epgsim.bench` or
`epgsim.predict.bench`, a summary printed, the JSON written atomically."""

from __future__ import annotations

from collections.abc import Callable

import click

from epgsim.atomic import check_writable_file, write_json
from epgsim.cli.common import FiniteRange, _seed_list
from epgsim.errors import UserError
from epgsim.scenario import load_scenario

#: FILE of the benchmarks that play a scenario, when none is given
DEFAULT_SCENARIO = "scenarios/us101_onramp.yaml"


@click.group()
def bench() -> None:
    """Benchmarks; each writes JSON (see README)."""


def bench_command(name: str, json_name: str, *options: Callable, scenario: bool = False, steal: bool = False,
                  summary: Callable[[dict], str] | None = None) -> Callable[[Callable[..., dict]], click.Command]:
    """Declare `epgsim bench NAME` from its measurement, ``measure(**params, log) -> dict``, whose
    docstring is the command's help. The command takes FILE first (``scenario``: a scenario file,
    default `DEFAULT_SCENARIO`, loaded once so that a bad one gives one clear error before anything
    runs), then ``options`` (click option decorators, in the order of the help), then ``--json OUT``
    (default results/bench/JSON_NAME). It measures (``log``: `click.echo`), records the share of
    the host's CPU time stolen meanwhile as ``host_cpu_steal_fraction`` (``steal``), prints
    ``summary(result)``, writes the JSON atomically and says where."""

    def declare(measure: Callable[..., dict]) -> click.Command:
        def command(json_out: str, **params) -> int:
            check_writable_file(json_out)
            if scenario:
                load_scenario(params["file"])  # a bad file: one clear error before anything runs
            if steal:
                from epgsim.bench import cpu_ticks, steal_fraction

                before = cpu_ticks()
            result = measure(**params, log=click.echo)
            if steal:
                result["host_cpu_steal_fraction"] = steal_fraction(before, cpu_ticks())
            if summary is not None:
                click.echo(summary(result))
            write_json(json_out, result)
            click.echo(f"wrote {json_out}")
            return 0

        command.__name__ = command.__qualname__ = f"bench_{name}"
        command.__doc__ = measure.__doc__
        f = click.option("--json", "json_out", type=click.Path(dir_okay=False), default=f"results/bench/{json_name}",
                         show_default=True)(command)
        for option in reversed(options):
            f = option(f)
        if scenario:
            f = click.argument("file", type=click.Path(dir_okay=False), default=DEFAULT_SCENARIO)(f)
        return bench.command(name)(f)

    return declare


def _quick(help: str):
    return click.option("--quick", is_flag=True, help=help)


def _repeats(default: int, help: str | None = None):
    return click.option("--repeats", type=click.IntRange(1, 20), default=default, show_default=True, help=help)


def _seeds(default: str):
    return click.option("--seeds", default=default, show_default=True, help="comma-separated")


def _every(default: float, high: float = 60, help: str = "seconds between the compared decisions"):
    return click.option("--every", "every_s", type=FiniteRange(0.2, high), default=default, show_default=True,
                        help=help)


@bench_command("sim", "sim.json", _quick("a short run (under 40 s)"))
def bench_sim(quick: bool, log) -> dict:
    """Simulated seconds per wall second: epgsim's loop against the bare simulator loop."""
    from epgsim.bench import bench_sim as measure

    return measure(quick=quick, log=log)


@bench_command("generate", "generate.json", _quick("fewer and shorter episodes"))
def bench_generate(quick: bool, log) -> dict:
    """Windows per wall second with 1 and 2 workers; generation against the bare simulator."""
    from epgsim.bench import bench_generate as measure

    return measure(quick=quick, log=log)


def _run_summary(r: dict) -> str:
    if "backends" in r:
        lines = [f"{b}: median {m['median_wall_s']:.1f} s wall ({m['median_closed_loop_s']:.1f} s in the closed loop), "
                 f"{m['decisions']} decisions; identical summaries: {m['identical_summaries']}"
                 for b, m in r["backends"].items()]
        lines += [f"{name}: {q['median_wall_s']:.2f} x the wall time for {r['duration_s']:.0f} s of scenario"
                  for name, q in r["ratios"].items()]
        return "\n".join(lines)
    return (f"median {r['median_wall_s']:.1f} s wall for {r['duration_s']:.0f} s of scenario; "
            f"identical summaries: {r['identical_summaries']}")


def _backend_list(text: str | None, file: str) -> list[str] | None:
    """``--backends``: distinct names of `epgsim.sim.BACKENDS`, comma-separated, each able to play
    FILE (the scenario loads with its ``backend`` set to it); or one clear error."""
    if text is None:
        return None
    from epgsim.sim import BACKENDS

    names = [x.strip() for x in text.split(",") if x.strip()]
    if not names or len(set(names)) != len(names) or any(n not in BACKENDS for n in names):
        raise UserError(f"--backends: distinct comma-separated names of {', '.join(BACKENDS)}, got {text!r}")
    for n in names:
        load_scenario(file, overrides={"backend": n})  # a scenario one backend cannot play: its clear error
    return names


@bench_command("run", "run.json", _repeats(3),
               click.option("--workers", type=click.IntRange(1, 64), default=None, help="passed to epgsim run"),
               click.option("--backends", default=None,
                            help="comma-separated, e.g. sumo,highway_env: the scenario on each (its backend set), "
                                 "run in turns; medians per backend and their ratios to the first"),
               click.option("--seconds", type=FiniteRange(5, 3600), default=None,
                            help="passed to epgsim run (the scenario's duration otherwise)"),
               scenario=True, steal=True, summary=_run_summary)
def bench_run(file: str, repeats: int, workers: int | None, backends: str | None, seconds: float | None,
              log) -> dict:
    """Wall time of the whole `epgsim run FILE` command, median of several fresh runs."""
    from epgsim.bench import bench_run as measure

    names = _backend_list(backends, file)
    more = {k: v for k, v in (("backends", names), ("seconds", seconds)) if v is not None}
    return measure(file, repeats=repeats, workers=workers, log=log, **more)


def _tail_summary(r: dict) -> str:
    return (f"{r['decisions']} decisions: narrowed {r['median_ms_narrowed']:.0f} ms against "
            f"{r['median_ms_full']:.0f} ms in full; neighbours moved {r['neighbour_deviation_after_narrowing_mean_m']} m "
            f"on average; plan effect {r['plan_effect_deviation_mean_m']} of {r['true_plan_effect_mean_m']} m; "
            f"oracle's choice the same at {100 * r['oracle_choice_same_fraction']:.0f}%")


@bench_command("tail", "branch_tail.json", _seeds("101,102"), _every(2.0), scenario=True, summary=_tail_summary)
def bench_tail(file: str, seeds: str, every_s: float, log) -> dict:
    """What narrowing the counterfactual branches' tails changes in the truth, and saves."""
    from epgsim.bench import bench_branch_tail as measure

    return measure(file, _seed_list(seeds), every_s, log=log)


def _noise_summary(r: dict) -> str:
    return (f"{r['decisions']} decisions: true plan effect behind the ego {r['true_plan_effect_behind_mean_m']} m; "
            f"another noise draw moves it by {r['plan_effect_moved_by_noise_behind_mean_m']} m "
            f"({r['plan_effect_moved_by_noise_behind_share']} of it) and the keep future by "
            f"{r['keep_moved_by_noise_behind_mean_m']} m")


@bench_command("noise", "plan_effect_noise.json", _seeds("101,102,103"), _every(5.0), scenario=True,
               summary=_noise_summary)
def bench_noise(file: str, seeds: str, every_s: float, log) -> dict:
    """How much of the true plan effect another draw of the drivers' noise moves."""
    from epgsim.bench import bench_noise as measure

    return measure(file, _seed_list(seeds), every_s, log=log)


def _reload_summary(r: dict) -> str:
    return (f"lane switches: {r['uninterrupted']['lane_switches']} uninterrupted, "
            f"{r['reloaded']['lane_switches']} with reloads; lateral moves over 0.3 m per step: "
            f"{r['uninterrupted']['lateral_moves_over_0_3_m']} and {r['reloaded']['lateral_moves_over_0_3_m']}")


@bench_command("reload", "reload_lane_changes.json", _seeds("101,102"),
               click.option("--seconds", type=FiniteRange(1, 600), default=30.0, show_default=True),
               _every(1.0, high=600,
                      help="seconds between two reloads (1: the closed loop's decisions; 5: the data generator's)"),
               scenario=True, summary=_reload_summary)
def bench_reload(file: str, seeds: str, seconds: float, every_s: float, log) -> dict:
    """Lane changes of the traffic played uninterrupted and with a state reload every --every s."""
    from epgsim.bench import bench_reload as measure

    return measure(file, _seed_list(seeds), seconds, every_s, log=log)


def _predict_summary(r: dict) -> str:
    lines = [f"N={n:>3}: " + "  ".join(f"K={k} {v:6.2f} ms" for k, v in row.items()) for n, row in r["ms"].items()]
    c = r["predictor_call_n30_k5"]
    lines.append(f"N= 30, K=5, the whole predictor call (numpy in and out): {c['call_ms']:.2f} ms "
                 f"(its forward alone {c['forward_ms']:.2f} ms, in the same loop)")
    if r["host_cpu_steal_fraction"]:
        lines.append(f"the host took {100 * r['host_cpu_steal_fraction']:.0f}% of the CPU time meanwhile (steal)")
    return "\n".join(lines)


@bench_command("predict", "predict.json", click.option("--checkpoint", default="default", show_default=True),
               click.option("--calls", type=click.IntRange(5, 10000), default=60, show_default=True),
               _repeats(5, "whole grids measured one after the other; ms = the median of the runs' medians"),
               steal=True, summary=_predict_summary)
def bench_predict(checkpoint: str, calls: int, repeats: int, log) -> dict:
    """Milliseconds per predictor call, K = 1, 3, 5, 10 plans for N = 10, 30, 60 agents."""
    from epgsim.predict.bench import bench_predict as measure

    return measure(checkpoint, calls=calls, repeats=repeats)
