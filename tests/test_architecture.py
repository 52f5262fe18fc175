"""The structure the code promises (docs/architecture.md): imports run one way, the metrics stay
numpy-only, modules stay small, and the project speaks of itself."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("epgsim", "planners")
MAX_MODULE_LINES = 520  # "about 500": a module one can read in one sitting


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = f
    return out


MODULES = _modules()


def _owner(name: str) -> str | None:
    """The project module an imported name belongs to (``epgsim.sim.base.Scene`` -> ``epgsim.sim.base``)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> list[tuple[str, tuple[str, ...]]]:
    """Every import of ``module`` (also inside functions and ``if TYPE_CHECKING``): (source
    module as written, the names imported from it)."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, ()) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            src = node.module or ""
            if node.level:
                base = package
                for _ in range(node.level - 1):
                    base = base.rpartition(".")[0]
                src = f"{base}.{src}" if src else base
            out.append((src, tuple(a.name for a in node.names)))
    return out


def _edges(module: str) -> set[str]:
    deps = set()
    for src, names in _imports(module):
        for full in (src, *(f"{src}.{n}" for n in names)):
            dep = _owner(full)
            # a package importing its own submodules is not a dependency of the design
            if dep and dep != module and not dep.startswith(module + "."):
                deps.add(dep)
    return deps


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    graph = {m: _edges(m) for m in MODULES}
    assert _cycles(graph) == []


def test_evaluate_imports_only_numpy_and_core():
    """epgsim/evaluate holds metrics over recorded arrays: no torch, predictor, simulator, loop."""
    allowed = {"epgsim.core", "epgsim.evaluate"}
    for m in (m for m in MODULES if m.startswith("epgsim.evaluate")):
        for src, _ in _imports(m):
            top = src.split(".")[0]
            assert top not in ("torch", "libsumo", "traci", "highway_env", "gymnasium"), (m, src)
            dep = _owner(src)
            if dep is not None:
                assert dep in allowed or dep.startswith("epgsim.evaluate."), (m, src)


def test_evaluate_imports_without_torch():
    mods = sorted(m for m in MODULES if m.startswith("epgsim.evaluate"))
    code = "import sys\n" + "".join(f"import {m}\n" for m in mods) + "print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"


def test_data_does_not_import_the_loop_or_private_names():
    for m in (m for m in MODULES if m.startswith("epgsim.data")):
        for src, names in _imports(m):
            dep = _owner(src)
            assert not (dep or "").startswith(("epgsim.closedloop", "epgsim.branching.nodes")), (m, src)
            if dep and not dep.startswith("epgsim.data"):
                assert not any(n.startswith("_") for n in names), (m, src, names)


def test_only_sim_imports_a_simulator():
    for m in MODULES:
        if m.startswith("epgsim.sim"):
            continue
        for src, _ in _imports(m):
            assert src.split(".")[0] not in ("libsumo", "traci", "highway_env"), (m, src)


def test_modules_are_small():
    long = {m: n for m, f in MODULES.items() if (n := len(f.read_text().splitlines())) > MAX_MODULE_LINES}
    assert long == {}


def _tracked_files() -> list[str]:
    out = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return out.stdout.split()


def test_the_project_speaks_of_itself():
    """No development history in names or text: dates or versions where a history matters."""
    words = ("sess" + "ion",)  # spelled apart so that this file passes its own test
    bad = []
    for name in _tracked_files():
        if any(w in name.lower() for w in words):
            bad.append(name)
            continue
        p = ROOT / name
        if not p.is_file():
            continue
        if p.suffix in {".py", ".md", ".txt", ".yaml", ".yml", ".json", ".csv", ".toml", ".sh", ".cfg"} or p.name == "Makefile":
            text = p.read_text(errors="replace").lower()
            if any(w in text for w in words) or re.search(r"\bissue #?\d+", text):
                bad.append(name)
    assert bad == []
