"""The Python API: what `import epgsim` gives (docs/python_api.md).

Every function here is a thin, documented entry to the module that does the work, with the
defaults the command line uses, so that a script does what ``epgsim run`` does::

    import epgsim

    scenario = epgsim.load_scenario("scenarios/us101_onramp.yaml", overrides={"duration_s": 12})
    result = epgsim.closed_loop(scenario, seed=11, selectors=("epg_mgcn", "keep"))
    for d in result.decisions:
        print(d.t_s, d.chosen)

Heavy modules (torch, the simulators) are imported only when a function needs them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from epgsim.closedloop import Decision, PlanPredictor, RunResult
    from epgsim.core import Scene
    from epgsim.scenario import Scenario
    from epgsim.sim.base import Backend
    from planners.base import Planner


def load_scenario(path: str | Path, overrides: dict | None = None) -> Scenario:
    """Read and validate a scenario YAML file (docs/scenarios.md).

    ``overrides`` are merged into the file's top level, e.g. ``{"duration_s": 12, "seed": 3}``.
    Raises `epgsim.scenario.ScenarioError` naming the file and every bad field."""
    from epgsim.scenario import load_scenario as _load

    return _load(path, overrides)


def make_backend(scenario: Scenario, collisions: str = "all") -> Backend:
    """The simulator the scenario names (``backend: sumo | highway_env``) behind the `Backend`
    protocol (`epgsim.sim.base`): ``reset(seed) -> Scene``, ``step(EgoCommand) -> Scene`` every
    0.2 s, ``branch()`` an exact and independent copy, ``close()``.

    collisions: ``"all"`` reports every collision in `Scene.collisions`; ``"ego"`` only the ego's."""
    from epgsim.sim import make_backend as _make

    return _make(scenario, collisions)


def load_predictor(checkpoint: str | Path = "default", threads: int | None = 1) -> PlanPredictor:
    """A predictor as the closed loop calls it: ``predict(window, plans) -> (K, N, 25, 2)``.

    checkpoint: ``"default"`` (the shipped EPG-MGCN checkpoint), a checkpoint file, or ``"cv"``
    (constant velocity, no torch). threads: torch's CPU threads (None leaves torch's default).
    Raises `epgsim.predict.checkpoint.CheckpointError` for a missing or invalid checkpoint."""
    from epgsim.predict.base import ConstantVelocityPredictor

    if str(checkpoint) == "cv":
        return ConstantVelocityPredictor().predict
    import torch

    from epgsim.predict import checkpoint as ck
    from epgsim.predict.base import TorchPredictor

    if threads is not None:
        torch.set_num_threads(threads)
    return TorchPredictor(ck.load(ck.resolve(checkpoint))[0]).predict


def load_planner(scenario: Scenario, plans: Sequence[str] | None = None) -> Planner:
    """The scenario's planner: its ``planner: module:Class`` if set, else the plan library
    (`planners.library`) restricted to ``plans`` (names) if given."""
    from planners.base import load_planner as _load

    return _load(scenario.planner, scenario, list(plans) if plans is not None else None)


def default_predictors(scenario: Scenario) -> dict[str, PlanPredictor]:
    """The closed loop's predictors: the scenario's checkpoint as ``epg_mgcn`` and constant
    velocity as ``cv``."""
    return {"epg_mgcn": load_predictor(scenario.predictor.checkpoint), "cv": load_predictor("cv")}


def counterfactual_step(backend: Backend, scenes: list[Scene], scenario: Scenario,
                        predictors: dict[str, PlanPredictor] | None = None, planner: Planner | None = None,
                        selectors: tuple[str, ...] = ()) -> Decision:
    """One what-if decision at the last of ``scenes`` (at least 16, the 3 s history): the
    planner's K plans, one batched prediction per predictor, K exact branches of ``backend``
    played for 5 s each, every plan scored on the predicted and on the true futures
    (`epgsim.closedloop.Decision`). ``backend`` is left where it was.

    predictors: name -> predictor (default `default_predictors`); planner: default
    `load_planner`; selectors: whose choices to record in ``Decision.chosen``."""
    from epgsim.closedloop import counterfactual_step as _step

    predictors = default_predictors(scenario) if predictors is None else predictors
    planner = load_planner(scenario) if planner is None else planner
    return _step(backend, scenes, scenario, planner, scenario.planner or "library", predictors, selectors)


def closed_loop(scenario: Scenario, seed: int | None = None,
                predictors: dict[str, PlanPredictor] | None = None, planner: Planner | None = None,
                selectors: tuple[str, ...] | None = None, workers: int | None = None,
                period_s: float = 1.0) -> RunResult:
    """Every selector's closed loop over the scenario's duration, as ``epgsim run`` plays it
    (docs/closed_loop.md): at each decision (every ``period_s``) a counterfactual step, and each
    selector goes on with its chosen plan; selectors that agree share one simulation.

    seed: default the scenario's; selectors: default ``epg_mgcn, cv, keep, oracle``; workers:
    simulation jobs at once (default one per core, at most 4; the result does not depend on it).
    Summaries: `epgsim.closedloop.report.summary(result, scenario.name, seed, wall_s)`."""
    from epgsim.closedloop import SELECTORS
    from epgsim.closedloop import closed_loop as _loop

    seed = scenario.seed if seed is None else seed
    planner = load_planner(scenario) if planner is None else planner
    loaded = (lambda: default_predictors(scenario)) if predictors is None else predictors
    return _loop(scenario, seed, planner, scenario.planner or "library", loaded,
                 tuple(selectors) if selectors else SELECTORS, period_s=period_s, workers=workers)


def generate(scenario_path: str | Path, out_dir: str | Path, episodes: int, seed: int | None = None,
             workers: int = 1, executor: str = "local", ray_address: str | None = None,
             progress: bool = False, overwrite: bool = False) -> dict:
    """Training windows of ``episodes`` episodes (``epgsim generate``): shards and a manifest in
    ``out_dir``, resumable, the same content hash for any worker count and executor
    (``local`` or ``ray``). A dataset of other settings in ``out_dir`` is refused unless
    ``overwrite`` (which replaces it whole). Returns the manifest."""
    from epgsim.data.generate import generate as _generate

    sc = load_scenario(scenario_path)
    return _generate(sc, str(scenario_path), out_dir, episodes, sc.seed if seed is None else seed,
                     workers=workers, executor=executor, ray_address=ray_address, progress=progress,
                     overwrite=overwrite)


def load_windows(data: str | Path) -> list:
    """The windows (`epgsim.data.windows.Window`) of a generated dataset directory or of an
    NGSIM CSV file or directory."""
    from epgsim.data.dataset import open_windows

    return open_windows(str(data))


def train(data: str | Path, out: str | Path, config: str | Path | None = None, resume: bool = False,
          progress: bool = False, **overrides) -> dict:
    """Train a predictor (``epgsim train``) on a dataset directory or NGSIM CSV: the best
    validation checkpoint written to ``out``; returns its metadata. config: a training recipe
    (configs/default.yaml is the shipped checkpoint's); ``overrides``: fields of
    `epgsim.predict.train.TrainConfig` (e.g. ``epochs=2``)."""
    from epgsim.predict.train import load_train_config
    from epgsim.predict.train import train as _train

    cfg = load_train_config(None if config is None else str(config), **overrides)
    return _train(cfg, str(data), str(out), resume=resume, progress=progress, log=lambda _m: None)
