"""`epgsim export` (a scenario as plain SUMO files) and the replay of a closed loop in SUMO
(`epgsim run --export-sumo`), run with plain `sumo` and the written replay.py."""

import subprocess
import sys
from xml.etree import ElementTree as ET

import numpy as np
import pytest
import sumolib
import yaml

from epgsim.scenario import parse_scenario
from epgsim.sim.sumo.export import config_text, ego_path_rows, ego_start_speed_mps, export_scenario

TINY = {"name": "x", "backend": "sumo", "seed": 3, "duration_s": 8,
        "road": {"type": "straight", "lanes": 3, "length_m": 600, "speed_limit_mps": 25.0},
        "traffic": {"demand_vph_per_lane": [600, 600, 600], "warmup_s": 5},
        "ego": {"lane": 0, "start_x_m": 150}}


def _fcd(cfg_dir, config, *extra) -> dict[str, list[tuple[float, float, float, str]]]:
    """Plain sumo on ``config``: per vehicle id, (time, x, y, lane) of every step (FCD output)."""
    out = cfg_dir / "fcd.xml"
    done = subprocess.run([sumolib.checkBinary("sumo"), "-c", str(cfg_dir / config), "--fcd-output", str(out), *extra],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    tracks: dict[str, list] = {}
    for step in ET.parse(out).getroot():
        for v in step:
            tracks.setdefault(v.get("id"), []).append((float(step.get("time")), float(v.get("x")), float(v.get("y")),
                                                        v.get("lane")))
    return tracks


def test_ego_start_speed():
    sc = parse_scenario(TINY)
    assert ego_start_speed_mps(sc, 30.0) == 20.0  # 0.8 x 25 m/s
    assert ego_start_speed_mps(sc, 15.0) == 15.0  # capped by the first edge's limit
    assert ego_start_speed_mps(parse_scenario({**TINY, "ego": {**TINY["ego"], "speed_mps": 12.5}}), 15.0) == 12.5


def test_config_text_keeps_the_backends_options():
    text = config_text(["sumo", "-n", "/w/net.net.xml", "-r", "/w/r.rou.xml", "--step-length", "0.2",
                        "--save-state.rng", "true", "--seed", "3"], {"net-file": "net.net.xml", "route-files": "r.rou.xml"}, 13.0)
    assert text == ('<configuration>\n    <net-file value="net.net.xml"/>\n    <route-files value="r.rou.xml"/>\n'
                    '    <step-length value="0.2"/>\n    <seed value="3"/>\n    <begin value="0"/>\n    <end value="13"/>\n'
                    '</configuration>\n')


def test_export_runs_in_plain_sumo_with_the_ego_keeping(tmp_path):
    sc = parse_scenario(TINY)
    e = export_scenario(sc, tmp_path / "out", 3)
    out = tmp_path / "out"
    assert e.config == "x.sumocfg" and (out / "x.sumocfg").is_file() and e.ego_depart_s == 5.0
    assert str(tmp_path) not in (out / "x.sumocfg").read_text()  # relative paths: the folder can move
    tracks = _fcd(out, "x.sumocfg", "--end", "9")
    ego = tracks["ego"]
    assert ego[0][0] == 5.0 and len(ego) == 20  # departs at the warm-up's end, drives to the end
    assert ego[0][1] == pytest.approx(150.0 + 2.4, abs=0.01)  # front bumper at its start
    assert {lane for *_, lane in ego} == {"m0_2"} and {y for _, _, y, _ in ego} == {(3 - 0 - 0.5) * 3.7}  # lane 0: SUMO's 2
    x = np.array([p[1] for p in ego])
    assert np.allclose(np.diff(x), 20.0 * 0.2, atol=1e-6)  # keeps 0.8 x 25 m/s
    assert len(tracks) > 5  # and the traffic drives


def test_export_command_refuses_a_full_folder_and_notes_highway_env(tmp_path, capsys):
    from epgsim.cli import main

    f = tmp_path / "h.yaml"
    f.write_text(yaml.safe_dump({**TINY, "backend": "highway_env"}))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(SystemExit) as ex:
        main(["export", str(f), "--out", str(tmp_path / "full")])
    assert ex.value.code == 2 and "not empty" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ex:
        main(["export", str(f), "--out", str(tmp_path / "full"), "--overwrite", "--seed", "9"])
    out = capsys.readouterr()
    assert ex.value.code == 0 and "traffic is SUMO's" in out.err and "sumo-gui -c" in out.out
    assert (tmp_path / "full" / "routes-9.rou.xml").is_file() and (tmp_path / "full" / "keep.txt").read_text() == "mine"


def test_ego_path_rows_front_bumper_and_angle():
    from epgsim.core import Scene

    sc = Scene(t=0.0, ids=np.array([0]), category=np.zeros(1, np.int8), xy=np.array([[10.0, 2.0]]),
               velocity=np.array([[20.0, 1.0]]), heading=np.array([np.pi / 2]), size=np.array([[4.0, 2.0]]),
               lane=np.zeros(1, np.int16), ego_id=0)
    ((t, x, y, angle, v), (t1, *_)) = ego_path_rows([sc, sc], 4.0, 7.0)
    assert (t, t1, v, angle) == (7.0, 7.2, 20.0, 0.0) and x == pytest.approx(10.0) and y == pytest.approx(4.0)


@pytest.mark.slow
def test_closed_loop_replay_in_plain_sumo(tmp_path):
    """A short closed loop (cv, keep), its export and replay.py headless: the ego drives exactly
    the recorded path, and the neighbours of its first seconds stay close to the run's."""
    from epgsim.closedloop import closed_loop
    from epgsim.predict.base import ConstantVelocityPredictor
    from epgsim.sim.sumo.export import write_replay
    from planners.base import load_planner

    sc = parse_scenario({**TINY, "duration_s": 9, "traffic": {"demand_vph_per_lane": [1500, 1500, 1500], "warmup_s": 20},
                         "plans": [{"name": "keep", "kind": "keep"}, {"name": "soft", "kind": "accelerate", "accel_mps2": 0.8}]})
    result = closed_loop(sc, 3, load_planner(None, sc), "library", {"cv": ConstantVelocityPredictor().predict},
                         ("cv", "keep"), workers=1)
    out = tmp_path / "replay"
    e = export_scenario(sc, out, 3)
    assert sorted(write_replay(e, sc, result.trajectories, "cv")) == ["ego_cv.csv", "ego_keep.csv", "replay.json", "replay.py"]
    done = subprocess.run([sys.executable, str(out / "replay.py"), "--", "--fcd-output", str(out / "fcd.xml")],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    fcd = {}
    for step in ET.parse(out / "fcd.xml").getroot():
        for v in step:
            fcd[(round(float(step.get("time")), 1), v.get("id"))] = (float(v.get("x")), float(v.get("y")))
    path = ego_path_rows(result.trajectories["cv"], sc.ego.length_m, 20.0)
    # Scene k is placed before the step from 20 + 0.2 k: SUMO's output labels that step 20 + 0.2 k
    got = np.array([fcd[(round(t, 1), "ego")] for t, *_ in path])
    assert np.abs(got - np.array([(x, y) for _, x, y, *_ in path])).max() < 0.01  # FCD has 2 decimals
    # the traffic is SUMO's own, reacting to the replayed ego: measured here, the run's neighbours
    inverse = {v: k for k, v in e.ids.items()}
    scenes = result.trajectories["cv"]
    errs = []
    for k, s in enumerate(scenes[:10]):
        for i, vid in enumerate(s.ids):
            key = (round(20.0 + 0.2 * k, 1), inverse.get(int(vid)))
            if key in fcd and int(vid) != s.ego_id:
                h = s.heading[i]
                front = s.xy[i] + s.size[i, 0] / 2.0 * np.array([np.cos(h), np.sin(h)])
                errs.append(np.hypot(*(np.array(fcd[key]) - front)))
    assert errs and np.median(errs) < 1.0, (np.median(errs), np.max(errs))


def test_run_export_sumo_refuses_a_full_folder_before_the_run(tmp_path, capsys):
    from epgsim.cli import main

    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(TINY))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(SystemExit) as ex:
        main(["run", str(f), "--out", str(tmp_path / "run"), "--export-sumo", str(tmp_path / "full")])
    assert ex.value.code == 2 and "--export-sumo" in capsys.readouterr().err and not (tmp_path / "run").exists()
