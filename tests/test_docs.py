"""The Python examples of README.md and docs/python_api.md run as written, and the API they use exists."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ("load_scenario", "make_backend", "load_predictor", "load_planner", "default_predictors",
       "counterfactual_step", "closed_loop", "generate", "load_windows", "train")


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.S | re.M)


def test_python_blocks_are_found():
    assert python_blocks(ROOT / "docs" / "python_api.md")
    assert len(python_blocks(ROOT / "README.md")) == 1


def test_the_api_is_exported_documented_and_light():
    code = ("import sys, epgsim\n"
            f"names = {API!r}\n"
            "assert all(getattr(epgsim, n).__doc__ for n in names)\n"
            "assert set(names) <= set(dir(epgsim))\n"
            "print('torch' in sys.modules, 'libsumo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]
    text = (ROOT / "docs" / "python_api.md").read_text()
    assert all(f"`{n}(" in text for n in API)


def _run(blocks: list[str], tmp_path: Path) -> None:
    script = tmp_path / "example.py"
    script.write_text("\n\n".join(blocks))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]


def scripts(blocks: list[str]) -> list[list[str]]:
    """The examples as scripts: a block that starts with its imports starts a new script, any
    other block goes on with the script before it (it uses that one's names)."""
    out: list[list[str]] = []
    for b in blocks:
        if b.startswith(("import ", "from ")) or not out:
            out.append([b])
        else:
            out[-1].append(b)
    return out


def test_examples_split_into_scripts():
    assert scripts(["import a\nx = 1\n", "print(x)\n", "from b import c\n"]) == [
        ["import a\nx = 1\n", "print(x)\n"], ["from b import c\n"]]


@pytest.mark.slow
def test_python_api_examples_run(tmp_path):
    """Every example of docs/python_api.md, each script in its own interpreter."""
    for i, blocks in enumerate(scripts(python_blocks(ROOT / "docs" / "python_api.md"))):
        (tmp_path / str(i)).mkdir()
        _run(blocks, tmp_path / str(i))


@pytest.mark.slow
def test_readme_example_runs(tmp_path):
    _run(python_blocks(ROOT / "README.md"), tmp_path)
