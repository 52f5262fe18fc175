import re
from pathlib import Path

import numpy as np
import pytest

from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, step_ego
from planners.library import KINDS, Plan, random_plan, realise

ROAD = RoadGeometry(n_lanes=3, lane_width_m=3.7)
LIM = EgoLimits(accel_max_mps2=2.0, decel_max_mps2=4.0)
EGO = EgoState(x_m=100.0, y_m=ROAD.lane_center_y(1), speed_mps=20.0, lane=1)


def test_keep_is_constant_speed():
    p = realise(Plan.of("keep"), EGO, ROAD, LIM)
    assert p.future.shape == (25, 2)
    assert np.allclose(p.future[:, 0], 100.0 + 20.0 * 0.2 * np.arange(1, 26))
    assert np.allclose(p.future[:, 1], EGO.y_m)
    assert not p.leaves_road and not p.breaks_comfort


def test_decelerate_left_path():
    p = realise(Plan.of("decelerate_left", accel_mps2=-1.0), EGO, ROAD, LIM)
    t = 0.2 * np.arange(1, 26)
    assert np.allclose(p.future[:, 0], 100.0 + 20.0 * t - 0.5 * t * t)
    assert p.future[-1, 1] == pytest.approx(ROAD.lane_center_y(0))
    assert p.speed[-1] == pytest.approx(15.0)


def test_plan_path_equals_what_backends_drive():
    """Backends integrate the ego with 2 (SUMO) or 3 (highway-env) substeps per step."""
    plan = Plan.of("accelerate_right", accel_mps2=1.5, lane_change_s=2.5, lane_change_at_s=0.4)
    p = realise(plan, EGO, ROAD, LIM)
    for substeps in (2, 3):
        e, xy = EGO, []
        for c in plan.commands():
            e = step_ego(e, c, LIM, ROAD, None, substeps)[-1]
            xy.append((e.x_m, e.y_m))
        assert np.abs(np.array(xy) - p.future).max() < 1e-9


def test_flags():
    left_edge = EgoState(x_m=0.0, y_m=ROAD.lane_center_y(0), speed_mps=20.0, lane=0)
    assert realise(Plan.of("change_left"), left_edge, ROAD, LIM).leaves_road
    assert realise(Plan.of("decelerate", accel_mps2=-6.0), EGO, ROAD, LIM).breaks_comfort

    # the closed loop's flag also checks the path against nuPlan's bounds: a 3 s lane change at
    # 20 m/s peaks at 2.3 m/s^2 across the road (bound 4.89), a 1.5 s one at 8.9 m/s^2; braking
    # at -4 m/s^2 is within both the ego's limits and the bounds, at -6 it is clipped
    from epgsim.closedloop import plan_flags
    from epgsim.evaluate.safety import plan_comfort

    plans = [realise(p, EGO, ROAD, LIM) for p in (Plan.of("change_left"), Plan.of("change_left", lane_change_s=1.5),
                                                  Plan.of("decelerate", accel_mps2=-4.0),
                                                  Plan.of("decelerate", accel_mps2=-6.0))]
    comforts = plan_comfort(np.stack([p.future for p in plans]), np.array([EGO.x_m, EGO.y_m]), 0.2)
    assert [f.breaks_comfort for f in plan_flags(plans, comforts)] == [False, True, False, True]
    assert comforts[1]["lat_acc_max"] == pytest.approx(8.9, abs=0.05)


def test_random_plan_deterministic_and_diverse():
    a = [random_plan(np.random.default_rng(3)) for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(0)
    kinds = {random_plan(rng).kind for _ in range(200)}
    assert kinds == set(KINDS)


def test_unknown_kind():
    with pytest.raises(ValueError, match="unknown plan kind"):
        Plan(name="x", kind="fly", accel_mps2=0.0)


def test_plan_follows_slow_leader_when_traffic_given():
    """'keep' at 20 m/s behind a leader at 10 m/s, 20 m ahead: capped by IDM it never reaches
    the leader's constant-velocity path; without traffic it would drive into it."""
    from epgsim.sim.base import Scene

    lead = Scene(t=0.0, ids=np.array([7]), category=np.zeros(1, np.int8), xy=np.array([[125.0, EGO.y_m]]),
                 velocity=np.array([[10.0, 0.0]]), heading=np.zeros(1), size=np.array([[4.8, 1.9]]),
                 lane=np.array([1], np.int16), ego_id=-1)
    lead_x = 125.0 + 10.0 * 0.2 * np.arange(1, 26)
    blind = realise(Plan.of("keep"), EGO, ROAD, LIM)
    assert (blind.future[:, 0] > lead_x - 4.8).any()
    p = realise(Plan.of("keep"), EGO, ROAD, LIM, traffic=lead)
    assert (lead_x - p.future[:, 0] - 4.8 > 1.0).all()
    assert p.speed[-1] < 12.0
    # the commands carry the accelerations used: replaying them gives the same path
    e, xy = EGO, []
    for c in p.commands:
        e = step_ego(e, c, LIM, ROAD, None, 2)[-1]
        xy.append((e.x_m, e.y_m))
    assert np.abs(np.array(xy) - p.future).max() < 1e-9


# -- user planners found relative to the scenario file (`planners.base.load_planner`) ------------

SCENARIO_YAML = "name: t\nbackend: sumo\nplanner: \"{spec}\"\n"
MY_PLANNER = '''
from helpers_{tag} import SECOND  # a plain import of a sibling module


class Mine:
    tag = "{tag}"

    def __init__(self, scenario):
        self.scenario = scenario

    def propose(self, window, ego, road, limits):
        from planners.library import Plan, realise

        return [realise(Plan.of("keep"), ego, road, limits), realise(Plan.of(SECOND), ego, road, limits)]
'''


def _user_dir(root, tag="a"):
    """A directory with a scenario naming ``my_planner:Mine`` and that module beside it."""
    d = root / f"scenarios_{tag}"
    d.mkdir(parents=True)
    (d / "x.yaml").write_text(SCENARIO_YAML.format(spec="my_planner:Mine"))
    (d / "my_planner.py").write_text(MY_PLANNER.format(tag=tag))
    (d / f"helpers_{tag}.py").write_text('SECOND = "decelerate"\n')
    return d


def _propose(planner):
    from planners.base import check_plans

    return [p.name for p in check_plans(planner.propose(None, EGO, ROAD, LIM), "user")]


def test_user_planner_beside_the_scenario_file(tmp_path, monkeypatch):
    """No PYTHONPATH, another cwd: ``my_planner.py`` next to x.yaml is found, proposes plans,
    and sys.path is left as it was."""
    import sys

    from epgsim.scenario import load_scenario
    from planners.base import load_planner

    d = _user_dir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    monkeypatch.delenv("PYTHONPATH", raising=False)
    before = list(sys.path)
    sc = load_scenario(d / "x.yaml")
    assert sc.source_dir == d
    p = load_planner(sc.planner, sc)
    assert type(p).__name__ == "Mine" and p.scenario is sc
    assert _propose(p) == ["keep", "decelerate"]
    assert sys.path == before
    assert "my_planner" not in sys.modules  # loaded under a name of its own


def test_two_scenario_directories_with_modules_of_the_same_name(tmp_path):
    from epgsim.scenario import load_scenario
    from planners.base import load_planner

    a, b = _user_dir(tmp_path, "a"), _user_dir(tmp_path, "b")
    pa = load_planner("my_planner:Mine", load_scenario(a / "x.yaml"))
    pb = load_planner("my_planner:Mine", load_scenario(b / "x.yaml"))
    assert (pa.tag, pb.tag) == ("a", "b")


def test_dotted_module_relative_to_the_scenario(tmp_path):
    """``pkg.mod:Cls`` is pkg/mod.py beside the scenario; relative imports inside pkg work."""
    from epgsim.scenario import load_scenario
    from planners.base import load_planner

    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "util.py").write_text('KIND = "accelerate"\n')
    (pkg / "mod.py").write_text(
        "from planners.library import Plan, realise\nfrom .util import KIND\n\n\n"
        "class Cls:\n    def __init__(self, scenario):\n        pass\n\n"
        "    def propose(self, window, ego, road, limits, traffic=None):\n"
        "        return [realise(Plan.of('keep'), ego, road, limits), realise(Plan.of(KIND), ego, road, limits)]\n")
    (tmp_path / "x.yaml").write_text(SCENARIO_YAML.format(spec="pkg.mod:Cls"))
    sc = load_scenario(tmp_path / "x.yaml")
    assert _propose(load_planner(sc.planner, sc)) == ["keep", "accelerate"]


def test_falls_back_to_a_normal_import(tmp_path):
    """A module not beside the scenario is imported normally (planners.*, installed modules);
    the very file a normal import loads is imported under its own name, not a second time."""
    from epgsim.scenario import load_scenario
    from planners.base import LibraryPlanner, load_planner

    (tmp_path / "x.yaml").write_text(SCENARIO_YAML.format(spec="planners.base:LibraryPlanner"))
    sc = load_scenario(tmp_path / "x.yaml")
    assert type(load_planner(sc.planner, sc)) is LibraryPlanner

    import user_planners  # tests/ is on the path under pytest (tests/test_loop.py relies on it too)

    beside_tests = sc.model_copy()
    beside_tests._source_dir = Path(user_planners.__file__).parent
    assert type(load_planner("user_planners:TwoPlans", beside_tests)) is user_planners.TwoPlans


def test_user_planner_without_pythonpath_in_a_fresh_interpreter(tmp_path):
    import os
    import subprocess
    import sys

    d = _user_dir(tmp_path)
    code = ("import sys; from epgsim.scenario import load_scenario; from planners.base import load_planner; "
            "sc = load_scenario(sys.argv[1]); print(type(load_planner(sc.planner, sc)).__name__)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    p = subprocess.run([sys.executable, "-c", code, str(d / "x.yaml")], capture_output=True, text=True,
                       cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "Mine"


@pytest.mark.parametrize("spec,msg", [
    (":Mine", "must be 'module:Class'"),
    ("my_planner:", "must be 'module:Class'"),
    ("my_planner.py:Mine", "name the module without '.py' (my_planner:Mine)"),
    ("../my_planner:Mine", "is not a module name"),
    ("my_planner:Nope", "'my_planner' has no class 'Nope'"),
    ("not_here:Mine", "cannot import module 'not_here': ModuleNotFoundError"),
    ("broken:Mine", "cannot import module 'broken' ("),
])
def test_bad_planner_specs_are_user_errors(tmp_path, spec, msg):
    from epgsim.errors import UserError
    from epgsim.scenario import load_scenario
    from planners.base import load_planner

    d = _user_dir(tmp_path)
    (d / "broken.py").write_text("raise RuntimeError('boom')\n")
    sc = load_scenario(d / "x.yaml")
    with pytest.raises(UserError, match=re.escape(msg)) as e:
        load_planner(spec, sc)
    if spec.startswith("not_here"):
        assert str(d) in str(e.value)  # says where it looked first
    if spec.startswith("broken"):
        assert "RuntimeError: boom" in str(e.value)
