"""The Planner seam: what users implement to propose candidate ego plans.

A planner receives the current situation and returns named candidate plans
(`planners.library.EgoPlan`: the ego's future centre at 5 Hz for 5 s in the world frame and
the backend commands that drive exactly that path). A user's planner is named in the scenario
as ``planner: "module:Class"``; the class is constructed with the scenario and checked against
the protocol by `load_planner`. The module is found relative to the scenario file's directory
(``my_planner.py`` or ``pkg/mod.py`` beside it; no PYTHONPATH needed), else by a normal import.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import importlib.util
import inspect
import sys
from pathlib import Path
from types import ModuleType
from typing import Protocol, runtime_checkable

import numpy as np

from epgsim.core import N_FUTURE, STEP_S, Scene
from epgsim.data.windows import Window, to_world
from epgsim.errors import UserError
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry
from planners.library import EgoPlan, Plan, realise


@runtime_checkable
class Planner(Protocol):
    """``propose(window, ego, road, limits) -> list[EgoPlan]`` with distinct names; ``window``
    holds the history of the ego (agent 0) and its neighbours in the window's local frame
    (``window.origin``, ``window.heading_rad``), ``ego`` the ego's exact kinematic state.

    A planner may also take a keyword ``traffic=None``: the closed loop then passes a Scene of
    every vehicle the ego perceives now (world frame, the ego not among them;
    `epgsim.perception.perceived_traffic`: within 60 m, further than the window's +/-27 m)."""

    def propose(self, window: Window, ego: EgoState, road: RoadGeometry, limits: EgoLimits) -> list[EgoPlan]: ...


class LibraryPlanner:
    """The default planner: the scenario's ``plans`` from the plan library, realised as given."""

    def __init__(self, scenario, names: list[str] | None = None):
        specs = scenario.plans
        if names:
            known = {p.name for p in specs}
            unknown = [n for n in names if n not in known]
            if unknown:
                raise UserError(f"--plans: unknown plan(s) {', '.join(unknown)}; the scenario has {', '.join(sorted(known))}")
            specs = [p for p in specs if p.name in names]
        self.plans = [Plan.from_spec(p) for p in specs]

    def propose(self, window: Window, ego: EgoState, road: RoadGeometry, limits: EgoLimits,
                traffic: Scene | None = None) -> list[EgoPlan]:
        """Every plan realised from ``ego``, its acceleration capped by IDM towards the leader
        in ``traffic`` (else the window's neighbours, `traffic_now`) at constant velocity."""
        if traffic is None and window is not None:
            traffic = traffic_now(window, ego)
        return [realise(p, ego, road, limits, traffic=traffic) for p in self.plans]


def takes_traffic(planner) -> bool:
    """Whether ``planner.propose`` accepts the ``traffic`` keyword (`Planner`)."""
    try:
        return "traffic" in inspect.signature(planner.propose).parameters
    except (TypeError, ValueError):
        return False


def traffic_now(window: Window, ego: EgoState) -> Scene:
    """The ego's neighbours at the window's current frame as a world-frame Scene (the ego not
    among them): velocity from the last history step, the ego's speed where unknown."""
    cur, prev = window.history_valid[1:, -1], window.history_valid[1:, -2]
    xy = to_world(window.history[1:, -1], window.origin, window.heading_rad)
    step = to_world(window.history[1:, -1], np.zeros(2), window.heading_rad) - to_world(
        window.history[1:, -2], np.zeros(2), window.heading_rad)
    vel = np.where((cur & prev)[:, None], step / STEP_S, np.array([ego.speed_mps, 0.0]))
    keep = cur
    n = int(keep.sum())
    return Scene(t=window.t_s, ids=window.ids[1:][keep], category=window.category[1:][keep], xy=xy[keep],
                 velocity=vel[keep], heading=np.arctan2(vel[keep, 1], np.maximum(vel[keep, 0], 1e-3)),
                 size=window.size[1:][keep], lane=window.lane[1:][keep], ego_id=-1,
                 collisions=np.zeros((0, 2), np.int64), teleports=np.zeros(n * 0, np.int64))


def _beside(directory: Path, module_name: str) -> Path | None:
    """The file ``module_name`` (dotted) names relative to ``directory``, if there is one."""
    base = directory.joinpath(*module_name.split("."))
    for f in (base.parent / (base.name + ".py"), base / "__init__.py"):
        if f.is_file():
            return f
    return None


def _same_file(a: str | None, b: Path) -> bool:
    try:
        return a is not None and Path(a).resolve() == b.resolve()
    except OSError:
        return False


def _import_beside(directory: Path, module_name: str) -> ModuleType:
    """Import ``module_name`` from ``directory`` under a package name of its own.

    The directory becomes the ``__path__`` of a synthetic package ``_epgsim_user_<hash>`` and the
    module is imported as ``_epgsim_user_<hash>.<module_name>``: the file beside the scenario is
    what is loaded even where a module of the same name exists elsewhere (or another scenario's
    directory holds one), packages and their relative imports work, and no other module is
    shadowed. The directory is also on ``sys.path`` while the module executes, as for a script
    run from it, so that its plain imports of siblings (``import helpers``) resolve; it is
    taken off again afterwards."""
    root = "_epgsim_user_" + hashlib.sha256(str(directory).encode()).hexdigest()[:16]
    if root not in sys.modules:
        pkg = importlib.util.module_from_spec(importlib.machinery.ModuleSpec(root, None, is_package=True))
        pkg.__path__ = [str(directory)]
        sys.modules[root] = pkg
    entry = str(directory)
    sys.path.insert(0, entry)
    try:
        return importlib.import_module(f"{root}.{module_name}")
    finally:
        try:
            sys.path.remove(entry)  # the first occurrence: the one inserted above
        except ValueError:
            pass  # the module took it off itself


def _import_planner_module(module_name: str, source_dir: Path | None) -> ModuleType:
    """The module of a planner spec: relative to ``source_dir`` first, else a normal import."""
    found = _beside(source_dir, module_name) if source_dir is not None else None
    beside = found is not None
    if beside:  # the very file a normal import loads (a scenario next to planners/, say): import it normally
        try:
            normal = importlib.util.find_spec(module_name)
        except Exception:  # noqa: BLE001 - not importable normally, or its parent package fails
            normal = None
        beside = normal is None or not _same_file(normal.origin, found)
    try:
        return _import_beside(source_dir, module_name) if beside else importlib.import_module(module_name)
    except Exception as e:  # noqa: BLE001 - a user's module may fail in any way
        where = f"{module_name!r} ({found})" if beside else repr(module_name)
        hint = ""
        if found is None and source_dir is not None and isinstance(e, ModuleNotFoundError):
            rel = module_name.replace(".", "/")
            hint = f" (looked for {rel}.py and {rel}/__init__.py in {source_dir}, the scenario's directory, first)"
        raise UserError(f"planner: cannot import module {where}: {type(e).__name__}: {e}{hint}") from None


def load_planner(spec: str | None, scenario, names: list[str] | None = None) -> Planner:
    """The scenario's planner: ``None`` -> `LibraryPlanner` (restricted to ``names`` if given);
    ``"module:Class"`` -> that class, constructed with the scenario and checked against
    `Planner` (``names`` does not apply: a user planner proposes its own plans).

    The module (``my_planner`` or dotted, ``pkg.mod``) is looked up first relative to the
    directory of the scenario's file (`epgsim.scenario.Scenario.source_dir`, set by
    `load_scenario`): ``my_planner.py``, ``pkg/mod.py`` or a package's ``__init__.py`` there,
    loaded by `_import_beside`; where there is none (or the scenario was not read from a file)
    it is imported normally (``planners.library``, an installed module, ``PYTHONPATH``)."""
    if spec is None:
        return LibraryPlanner(scenario, names)
    module_name, colon, cls_name = spec.partition(":")
    if not colon or not module_name or not cls_name:
        raise UserError(f"planner: must be 'module:Class', got {spec!r}")
    if module_name.endswith(".py"):
        raise UserError(f"planner: name the module without '.py' ({module_name[:-3]}:{cls_name}), got {spec!r}")
    if not all(part.isidentifier() for part in module_name.split(".")):
        raise UserError(f"planner: {module_name!r} is not a module name: a Python module such as my_planner "
                        "or pkg.mod, found relative to the scenario file's directory (no paths)")
    module = _import_planner_module(module_name, getattr(scenario, "source_dir", None))
    cls = getattr(module, cls_name, None)
    if cls is None or not inspect.isclass(cls):
        raise UserError(f"planner: {module_name!r} has no class {cls_name!r}")
    propose = getattr(cls, "propose", None)
    if propose is None or not callable(propose):
        raise UserError(f"planner: {spec} has no method propose(window, ego, road, limits)")
    params = list(inspect.signature(propose).parameters)
    if len(params) not in (5, 6) or (len(params) == 6 and params[5] != "traffic"):
        raise UserError(f"planner: {spec}.propose must take (self, window, ego, road, limits[, traffic]), "
                        f"takes ({', '.join(params)})")
    try:
        planner = cls(scenario)
    except Exception as e:  # noqa: BLE001
        raise UserError(f"planner: {spec}(scenario) failed: {e}") from None
    return planner


def check_plans(plans: object, spec: str) -> list[EgoPlan]:
    """What a planner returned, checked: a non-empty list of EgoPlans with distinct names."""
    if not isinstance(plans, list) or not plans or not all(isinstance(p, EgoPlan) for p in plans):
        raise UserError(f"planner: {spec}.propose must return a non-empty list of planners.library.EgoPlan")
    names = [p.name for p in plans]
    if len(set(names)) != len(names):
        raise UserError(f"planner: {spec}.propose returned duplicate plan names {names}")
    if "keep" not in names:
        raise UserError(f"planner: {spec}.propose must include a plan named 'keep' (the reference for plan effects)")
    for p in plans:
        if p.future.shape != (N_FUTURE, 2):
            raise UserError(f"planner: plan {p.name!r} has a future of shape {p.future.shape}, expected ({N_FUTURE}, 2)")
    return plans
