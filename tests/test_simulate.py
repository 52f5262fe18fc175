"""`epgsim simulate` end to end: the NGSIM CSV it writes reads back to the same tracks."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from epgsim.data.ngsim import read_ngsim_csv
from epgsim.scenario import parse_scenario
from epgsim.simulate import run_keep

TINY = {
    "name": "tiny_sim", "backend": "sumo", "seed": 5, "duration_s": 6,
    "road": {"type": "straight", "lanes": 3, "length_m": 900,
             "bottleneck": {"start_x_m": 750, "length_m": 100, "speed_limit_mps": 9.0}},
    "traffic": {"demand_vph_per_lane": [1800, 1900, 2000], "warmup_s": 50,
                "mix": {"car": 0.7, "truck": 0.2, "motorcycle": 0.1}},
    "ego": {"lane": 1, "start_x_m": 400},
}


@pytest.mark.slow
def test_simulate_writes_ngsim_csv_that_reads_back(tmp_path):
    f = tmp_path / "tiny.yaml"
    f.write_text(yaml.safe_dump(TINY))
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "epgsim.cli", "simulate", str(f), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "collisions 0" in p.stdout and "truck" in p.stdout
    assert (out / "time_space.png").stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["collisions"] == 0 and summary["teleports"] == 0

    expected = run_keep(parse_scenario(TINY), 6.0, 5, progress=False).tracks
    [back] = read_ngsim_csv(out / "tracks.csv", n_lanes=3, lane_width_m=3.7)
    assert np.array_equal(back.ids, expected.ids)
    assert np.array_equal(back.valid, expected.valid)
    v = expected.valid
    err = np.abs(back.xy - expected.xy)
    # NGSIM has no heading column: the reader re-derives it from motion to move the front
    # bumper back to the centre: exact (3 decimals in feet) for vehicles that keep their lane,
    # within length/2 * heading error for those that change lanes.
    keeps_lane = (np.abs(expected.heading) * v).max(axis=0) < 1e-9
    assert keeps_lane.sum() > 10
    assert err[v & keeps_lane].max() < 2e-3
    # lane changers: the error is exactly the front-to-centre offset under the two headings
    half = expected.size[None, :, 0] / 2.0
    h, h2 = expected.heading, back.heading
    assert (err[..., 0] <= half * np.abs(np.cos(h) - np.cos(h2)) + 2e-3)[v].all()
    assert (err[..., 1] <= half * np.abs(np.sin(h) - np.sin(h2)) + 2e-3)[v].all()
    assert err[v].mean() < 5e-3
    assert np.abs(np.hypot(*back.velocity[v].T) - np.hypot(*expected.velocity[v].T)).max() < 2e-3
    assert np.array_equal(back.category, expected.category)
    assert np.array_equal(back.lane[v], expected.lane[v])
    assert np.abs(back.size - expected.size).max() < 2e-3
    assert summary["vehicles_per_class"]["truck"] == int((expected.category == 1).sum())


def test_host_steal_fraction_from_cpu_counters(tmp_path):
    from epgsim.bench import cpu_ticks, steal_fraction

    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 20 300 0 0 0 80 0 0\ncpu0 1 2 3\n")
    before = cpu_ticks(str(stat))
    assert before == [100, 0, 20, 300, 0, 0, 0, 80, 0, 0]
    after = [160, 0, 30, 330, 0, 0, 0, 180, 0, 0]  # +60 user, +10 system, +30 idle, +100 steal
    assert steal_fraction(before, after) == 0.5
    assert steal_fraction(None, after) is None and steal_fraction(before, before) is None
    assert cpu_ticks(str(tmp_path / "missing")) is None
