"""Plans do what their names say (`planners.library.realise`): on a free road `accelerate`
raises the speed towards the road's limit (or the plan's target speed), `keep` holds its speed
exactly, and with a close slower leader IDM still caps every plan."""

import numpy as np
import pytest

from epgsim.core import STEP_S, Scene
from epgsim.scenario import ScenarioError, parse_scenario
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, step_ego
from planners.library import Plan, realise, speed_target

ROAD = RoadGeometry(n_lanes=3, lane_width_m=3.7)
LIM = EgoLimits(accel_max_mps2=2.0, decel_max_mps2=4.0, idm_desired_speed_mps=30.0)  # a 30 m/s road
EGO = EgoState(x_m=100.0, y_m=ROAD.lane_center_y(1), speed_mps=24.0, lane=1)  # cruise speed 24 m/s
T = STEP_S * np.arange(1, 26)


def _scene(x_m: list[float], lane: list[int], speed_mps: list[float]) -> Scene:
    n = len(x_m)
    return Scene(t=0.0, ids=np.arange(1, n + 1), category=np.zeros(n, np.int8),
                 xy=np.array([[x, ROAD.lane_center_y(ln)] for x, ln in zip(x_m, lane)]).reshape(n, 2),
                 velocity=np.array([[v, 0.0] for v in speed_mps]).reshape(n, 2), heading=np.zeros(n),
                 size=np.tile([4.8, 1.9], (n, 1)), lane=np.array(lane, np.int16), ego_id=-1)


#: a free road: nobody ahead in the ego's lane (a follower behind it, a car ahead in the next lane)
FREE = _scene([80.0, 130.0], [1, 0], [24.0, 24.0])


def _accels(p) -> np.ndarray:
    return np.array([c.acceleration for c in p.commands])


def test_keep_holds_its_speed_exactly_on_a_free_road():
    p = realise(Plan.of("keep"), EGO, ROAD, LIM, traffic=FREE)
    assert (p.speed == 24.0).all() and (_accels(p) == 0.0).all()
    assert np.allclose(p.future[:, 0], 100.0 + 24.0 * T, rtol=0, atol=1e-9)
    # also faster than its cruise speed (after an accelerate chosen earlier): no pull back to 24 m/s
    fast = EgoState(x_m=100.0, y_m=EGO.y_m, speed_mps=28.0, lane=1, cruise_mps=24.0)
    assert (realise(Plan.of("keep"), fast, ROAD, LIM, traffic=FREE).speed == 28.0).all()


def test_accelerate_magnitudes_differ_on_a_free_road_and_both_lead_keep():
    keep = realise(Plan.of("keep"), EGO, ROAD, LIM, traffic=FREE)
    soft = realise(Plan.of("accelerate", accel_mps2=0.8), EGO, ROAD, LIM, traffic=FREE)
    hard = realise(Plan.of("accelerate", accel_mps2=2.0), EGO, ROAD, LIM, traffic=FREE)
    # each at its own magnitude (no IDM free-road term to hold both back near the limit) until
    # the road's 30 m/s: soft gains 4 m/s in 5 s, hard reaches 30 m/s after 3 s and holds it
    assert (_accels(soft) == 0.8).all()
    assert (_accels(hard)[:15] == 2.0).all() and (_accels(hard)[15:] == 0.0).all()
    np.testing.assert_allclose(soft.speed, 24.0 + 0.8 * T, atol=1e-9)
    assert hard.speed.max() == pytest.approx(30.0) and hard.speed[-1] == pytest.approx(30.0)
    assert hard.future[-1, 0] > soft.future[-1, 0] + 1.0 > keep.future[-1, 0] + 2.0
    # the commands carry the accelerations used: a backend replaying them drives the same path
    e, xy = EGO, []
    for c in hard.commands:
        e = step_ego(e, c, LIM, ROAD, None, 2)[-1]
        xy.append((e.x_m, e.y_m))
    assert np.abs(np.array(xy) - hard.future).max() < 1e-9


def test_accelerate_stops_at_the_speed_limit_and_at_its_target():
    assert speed_target(Plan.of("accelerate"), LIM) == 30.0 and speed_target(Plan.of("decelerate"), LIM) is None
    near = EgoState(x_m=0.0, y_m=EGO.y_m, speed_mps=29.0, lane=1)
    p = realise(Plan.of("accelerate", accel_mps2=2.0), near, ROAD, LIM)  # no traffic: the plan alone
    assert np.allclose(p.speed[:3], [29.4, 29.8, 30.0], rtol=0, atol=1e-12) and (p.speed[2:] == p.speed[2]).all()
    to25 = realise(Plan.of("accelerate", accel_mps2=2.0, target_speed_mps=25.0), EGO, ROAD, LIM)
    assert np.allclose(to25.speed[:3], [24.4, 24.8, 25.0], atol=1e-12) and (to25.speed[2:] == to25.speed[2]).all()
    # a target below the ego's speed: it holds its speed
    below = realise(Plan.of("accelerate", accel_mps2=1.0, target_speed_mps=20.0), EGO, ROAD, LIM, traffic=FREE)
    assert (below.speed == 24.0).all()


def test_decelerate_to_a_target_speed_then_hold():
    p = realise(Plan.of("decelerate", accel_mps2=-2.0, target_speed_mps=20.0), EGO, ROAD, LIM)
    assert np.allclose(p.speed[:10], 24.0 - 0.4 * np.arange(1, 11), atol=1e-9)
    assert np.allclose(p.speed[10:], 20.0, atol=1e-9)
    # without a target it brakes for the whole 5 s, as before
    assert realise(Plan.of("decelerate", accel_mps2=-2.0), EGO, ROAD, LIM).speed[-1] == pytest.approx(14.0)


def test_close_slower_leader_still_caps_accelerate_and_braking_is_unchanged():
    lead = _scene([120.0], [1], [15.0])  # 15.2 m bumper gap, 9 m/s slower
    acc = realise(Plan.of("accelerate", accel_mps2=2.0), EGO, ROAD, LIM, traffic=lead)
    v, s_star = 24.0, 2.0 + 24.0 * 1.2 + 24.0 * 9.0 / (2.0 * np.sqrt(2.0 * 2.0))
    idm = 2.0 * (1.0 - (v / 30.0) ** 4 - (s_star / 15.2) ** 2)  # IDM towards the leader, desired 30 m/s
    assert _accels(acc)[0] == pytest.approx(max(idm, -8.0), abs=1e-9) and _accels(acc)[0] < -4.0
    lead_x = 120.0 + 15.0 * T
    assert (lead_x - acc.future[:, 0] - 4.8 > 0.5).all()  # it follows, never reaches the leader
    # decelerate and keep: IDM's desired speed is the cruise speed, exactly as before
    for plan in (Plan.of("decelerate", accel_mps2=-2.0), Plan.of("keep")):
        p = realise(plan, EGO, ROAD, LIM, traffic=lead)
        e = EGO
        for k, c in enumerate(p.commands):
            old_cap = e.idm_cap(c, LIM, 120.0 + 15.0 * k * STEP_S - e.x_m - 4.8, 15.0)
            assert c.acceleration == min(plan.accel_mps2, old_cap)
            e = step_ego(e, c, LIM, ROAD, None, 1)[-1]


BASE = {"name": "t", "backend": "sumo", "plans": [{"name": "keep", "kind": "keep"}]}


def test_plan_spec_target_speed_validation():
    s = parse_scenario({**BASE, "plans": [*BASE["plans"], {"name": "to25", "kind": "accelerate", "target_speed_mps": 25.0}]})
    assert s.plans[1].target_speed_mps == 25.0 and Plan.from_spec(s.plans[1]).target_speed_mps == 25.0
    assert "target_speed_mps" not in s.model_dump()["plans"][0]  # unset: left out (content hashes stay)
    for bad, msg in (({"name": "k2", "kind": "change_left", "target_speed_mps": 20.0}, "plans[1].target_speed_mps: kind"),
                     ({"name": "a", "kind": "accelerate", "target_speed_mps": 46.0}, "plans[1].target_speed_mps: must be in [0, 45]")):
        with pytest.raises(ScenarioError, match=msg.replace("[", r"\[").replace("]", r"\]")):
            parse_scenario({**BASE, "plans": [*BASE["plans"], bad]})


def test_library_planner_realises_the_scenarios_target_speed():
    from planners.base import LibraryPlanner

    sc = parse_scenario({**BASE, "plans": [*BASE["plans"], {"name": "to25", "kind": "accelerate", "accel_mps2": 2.0,
                                                             "target_speed_mps": 25.0}]})
    keep, to25 = LibraryPlanner(sc).propose(None, EGO, ROAD, LIM)
    assert (keep.speed == 24.0).all() and np.allclose(to25.speed[2:], 25.0, atol=1e-12)
