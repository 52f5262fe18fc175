"""A user's SUMO network on the SUMO backend: a network that netconvert wrote gives the same
Scenes as the generated road it was written from, and the shared real-world scenes run."""

import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from backend_checks import TINY_ONRAMP, play

from epgsim.scenario import parse_scenario
from epgsim.sim.base import KEEP, EgoCommand
from epgsim.sim.sumo import SumoBackend
from epgsim.sim.sumo.network import write_network

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT.parent / "shared" / "data"
STRAIGHT = {"name": "straight", "backend": "sumo", "duration_s": 10,
            "road": {"type": "straight", "lanes": 3, "length_m": 800, "speed_limit_mps": 30.0},
            "traffic": {"preset": "free", "warmup_s": 30}, "ego": {"lane": 1, "start_x_m": 300}}


def _as_sumo_net(generated: dict, net: Path) -> dict:
    """The same scenario on the network file written from it: only the road's description changes."""
    road = generated["road"]
    data = copy.deepcopy(generated)
    data["road"] = {"type": "sumo_net", "net_file": str(net)}
    if "ramp" in road:
        data["road"]["entry_demand_vph"] = road["ramp"]["demand_vph"]
    data["traffic"]["source"] = "epgsim"
    return data


@pytest.mark.slow
@pytest.mark.parametrize("generated", [STRAIGHT, {**TINY_ONRAMP, "duration_s": 10}], ids=["straight", "onramp"])
def test_a_network_written_by_netconvert_gives_the_generated_roads_scenes(tmp_path, generated):
    gen = parse_scenario(generated)
    net = write_network(gen, tmp_path)
    mine = parse_scenario(_as_sumo_net(generated, net), tmp_path / "x.yaml")
    assert (mine.road.lanes, mine.road.lane_width_m) == (gen.road.lanes, gen.road.lane_width_m)
    assert mine.road.length_m == pytest.approx(gen.road.length_m, abs=0.05)
    cmds = [KEEP] * 5 + [EgoCommand(acceleration=1.0, lane_change=1)] + [KEEP] * 9
    runs = []
    for s in (gen, mine):
        b = SumoBackend(s)
        runs.append([b.reset(5)] + play(b, cmds))
        b.close()
    for a, b in zip(*runs):
        assert np.array_equal(a.ids, b.ids) and np.array_equal(a.category, b.category)
        assert np.array_equal(a.lane, b.lane)
        np.testing.assert_allclose(a.size, b.size)
        np.testing.assert_allclose(a.xy, b.xy, atol=0.05)
        np.testing.assert_allclose(a.velocity, b.velocity, atol=0.05)
    assert len(runs[0][-1]) > 10


def _run(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "epgsim.cli", *args], capture_output=True, text=True, cwd=tmp_path,
                          timeout=600)


@pytest.mark.slow
@pytest.mark.skipif(not SCENES.is_dir(), reason="the shared SUMO scenes are not present")
@pytest.mark.parametrize("scene,command", [("sumo_us101_scenes/USA_US101-10_1_I-1-1", "run"),
                                           ("sumo_us101_scenes/USA_US101-2_1_I-1-1", "simulate"),
                                           ("sumo_us101_scenes/USA_US101-8_3_I-1-1", "run"),
                                           ("sumo_highway_scenes/DEU_A9-1_1_I-1-1", "run")])
def test_the_shared_real_world_scenes_run_from_their_configuration(tmp_path, scene, command):
    cfg = SCENES / scene / f"{Path(scene).name}.sumo.cfg"
    args = [command, str(cfg), "--out", str(tmp_path / "out")]
    if scene.startswith("sumo_highway") and command == "run":
        args += ["--seconds", "10"]
    done = _run(args, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    assert "honoured" in done.stdout + done.stderr  # the configuration's settings are reported
    summary = yaml.safe_load((tmp_path / "out" / "summary.json").read_text())
    assert summary  # written
