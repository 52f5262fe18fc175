"""`epgsim run --animate --what-if` (highway-env) and `epgsim compare --animate` (SUMO): the figures,
the animation, figures.json and report.html of a real (tiny) closed loop; bad choices refused."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from epgsim.predict import checkpoint as ck
from epgsim.predict.model import EPGMGCN, ModelConfig

#: a short closed loop on a small road with a bottleneck, 2 plans
TINY = {
    "name": "tiny_fig", "seed": 2, "duration_s": 9,
    "road": {"type": "straight", "lanes": 3, "length_m": 800,
             "bottleneck": {"start_x_m": 650, "length_m": 100, "speed_limit_mps": 9.0}},
    "traffic": {"demand_vph_per_lane": [1800, 1900, 2000], "warmup_s": 40},
    "ego": {"lane": 1, "start_x_m": 350},
    "plans": [{"name": "keep", "kind": "keep"}, {"name": "change_left", "kind": "change_left"}],
}


def _epgsim(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "epgsim.cli", *args], capture_output=True, text=True, timeout=300)


def _scenario(tmp_path: Path, backend: str) -> Path:
    torch.manual_seed(0)
    cfg = ModelConfig(hidden=8)
    ck.save(tmp_path / "m.pt", EPGMGCN(cfg), cfg, {"model_name": "epg_mgcn"})
    f = tmp_path / f"{backend}.yaml"
    f.write_text(yaml.safe_dump({**TINY, "backend": backend, "predictor": {"checkpoint": str(tmp_path / "m.pt")}}))
    return f


def _gif(path: Path) -> tuple[int, tuple[int, int]]:
    from PIL import Image

    with Image.open(path) as im:
        return im.n_frames, im.size


@pytest.mark.slow
def test_run_animates_on_highway_env_and_compare_on_sumo(tmp_path):
    """Both commands, both backends, at the cost of one run and one compare."""
    out = tmp_path / "run"
    p = _epgsim("run", str(_scenario(tmp_path, "highway_env")), "--out", str(out), "--selectors", "cv,keep",
                "--animate", "worst", "--what-if", "4")
    assert p.returncode == 0, p.stderr
    index = json.loads((out / "figures.json").read_text())
    assert {"what_if.png", "safety_timeline.png", "error_vs_horizon.png", "animation.gif"} <= set(index)
    assert any(k.startswith("what_if/t004.0_") for k in index)  # --what-if 4
    assert all((out / k).is_file() for k in index)
    assert _gif(out / "animation.gif")[0] == 26
    page = (out / "report.html").read_text()
    assert 'src="animation.gif"' in page and "what_if/t004.0_" in page and (out / "scenario.json").is_file()

    c = _epgsim("compare", str(_scenario(tmp_path, "sumo")), "--at", "4", "--out", str(tmp_path / "cmp"), "--animate")
    assert c.returncode == 0, c.stderr
    frames, size = _gif(tmp_path / "cmp" / "animation.gif")
    assert frames == 26 and size[0] == 720  # 9 in at 80 dpi
    assert 'src="animation.gif"' in (tmp_path / "cmp" / "report.html").read_text()


def test_bad_animate_and_what_if_are_refused_before_the_run(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump({**TINY, "backend": "sumo"}))
    p = _epgsim("run", str(f), "--animate", "soon", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "--animate: typical, worst or a time in seconds, got 'soon'" in p.stderr
    p = _epgsim("run", str(f), "--what-if", "all,nan", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "--what-if" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()
