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
    from epgsim.evaluate.safety import plan_comfort
    from epgsim.loop import plan_flags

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
