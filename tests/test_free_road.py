"""A user's own first road (scenarios/free_flow.yaml: 3 lanes, free traffic, a 30 m/s limit):
the ego departs below the limit, and plans do what their names say in the simulator."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_accelerate_gains_ground_over_keep_and_by_its_magnitude_on_a_free_road(tmp_path):
    out = tmp_path / "cmp"
    done = subprocess.run([sys.executable, "-m", "epgsim.cli", "compare", "scenarios/free_flow.yaml", "--at", "4",
                           "--plans", "keep=keep,soft=accelerate:0.8,hard=accelerate:2.0,brake=decelerate:-1.5",
                           "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    with open(out / "plans.csv") as f:
        progress = {r["plan"]: float(r["progress_m"]) for r in csv.DictReader(f)}  # the true, simulated path
    assert progress["brake"] + 5.0 < progress["keep"] < progress["soft"] - 5.0 < progress["hard"] - 8.0
