"""The far-lane entrant check (`epgsim.evaluate.entrants`) on hand-built scenes."""

import numpy as np
import pytest

from epgsim.evaluate.entrants import far_lane_entrants
from epgsim.scenario import parse_scenario
from epgsim.sim.ego import min_jerk

DT = 0.2
T = DT * np.arange(1, 26)
W = 3.7


def _plan(lateral_m: float, speed_mps: float = 14.5) -> np.ndarray:
    return np.stack([speed_mps * T, lateral_m * min_jerk(T / 3.0)], -1)


def test_min_jerk_ends_and_middle():
    assert min_jerk(np.array([-1.0, 0.0, 0.5, 1.0, 2.0])).tolist() == [0.0, 0.0, 0.5, 1.0, 1.0]


def test_only_the_lane_beyond_the_target_lane_enters():
    plans = np.stack([_plan(0.0), _plan(-W), _plan(W), _plan(-1.0)])  # keep, right, left, a drift
    xy0 = np.array([[-3.0, -2 * W], [5.0, -W], [0.0, 2 * W], [np.nan, np.nan], [10.0, -2 * W - 2.0]])
    v0 = np.array([[16.0, 0.0], [15.0, 0.0], [8.0, 0.0], [np.nan, np.nan], [12.0, 0.0]])
    fut, valid = far_lane_entrants(plans, xy0, v0, W, 3.0, DT)
    assert fut.shape == (4, 5, 25, 2) and valid.shape == (4, 5, 25)
    assert not valid[0].any() and not valid[3].any()  # no lane change: nothing; a 1 m drift is none
    # change right: the car two lanes right (0) enters; the one in the target lane (1) is already
    # predicted; the one 2 m further right (4) is beyond the far lane's half width
    assert valid[1].any(axis=1).tolist() == [True, False, False, False, False]
    assert valid[2].any(axis=1).tolist() == [False, False, True, False, False]  # left: the car two lanes left
    # the entrant keeps its speed along the road and moves one lane towards the ego in 3 s
    assert fut[1, 0, 6] == pytest.approx([-3.0 + 16.0 * 1.4, -2 * W + W * float(min_jerk(np.array(1.4 / 3.0)))])
    assert fut[1, 0, 14, 1] == pytest.approx(-W)  # t = 3 s: in the target lane's centre
    assert fut[2, 2, 24] == pytest.approx([0.0 + 8.0 * 5.0, W])


def test_a_two_lane_change_takes_the_lane_beyond_its_own_target():
    plans = np.stack([_plan(-2 * W)])  # ends two lanes right: target lane -2 W, beyond it -3 W
    xy0 = np.array([[0.0, -2 * W], [0.0, -3 * W]])
    _, valid = far_lane_entrants(plans, xy0, np.array([[15.0, 0.0], [15.0, 0.0]]), W, 3.0, DT)
    assert valid[0].any(axis=1).tolist() == [False, True]


def _ego_window():
    from epgsim.data.windows import Window

    hist = np.zeros((1, 16, 2))
    hist[0, :, 0] = 14.5 * DT * np.arange(-15, 1)
    return Window(history=hist, history_valid=np.ones((1, 16), bool), future=np.zeros((1, 25, 2)),
                  future_valid=np.zeros((1, 25), bool), category=np.zeros(1, np.int8), ids=np.array([0]),
                  size=np.array([[4.5, 1.8]]), lane=np.zeros(1, np.int16), ego_plan=np.zeros((25, 2)),
                  origin=np.zeros(2), heading_rad=0.0, t_s=53.0, kind="planned", frame=15, scene_id="", source="loop")


def test_an_overlap_at_t0_is_not_made_an_entrant_collision():
    # a car overlapping the ego now from behind, in its lane (a rear-end: not the ego's fault):
    # the plans' safety is the same with the check (its copy, never an entrant, sits on it at t0)
    from epgsim.closedloop import predicted_safety
    from epgsim.perception import OutsideWindow

    xy0 = np.array([[-3.0, 0.0]])
    out = OutsideWindow(np.array([9]), xy0, xy0[:, None] + np.array([20.0, 0.0]) * T[None, :, None], np.array([[4.5, 1.8]]))
    plans = np.stack([_plan(0.0), _plan(-W), _plan(W)])
    pred = {"cv": plans[:, None]}
    off = predicted_safety(_ego_window(), plans, pred, out)["cv"]
    on = predicted_safety(_ego_window(), plans, pred, out, entrants=(W, 3.0))["cv"]
    assert all(r.collided for r in off) and not any(r.at_fault_collision for r in off)
    assert not any(r.at_fault_collision for r in on)


def test_predicted_safety_sees_the_entrant_only_with_the_check():
    """The seed-101 collision, idealised: the ego at 14.5 m/s changes right over 3 s; a car two
    lanes right, 3.1 m behind at 16 m/s, perceived outside the window, keeps its lane in the
    forecast. With the check its copy changes into the ego's target lane and meets the ego."""
    from epgsim.closedloop import predicted_safety
    from epgsim.perception import OutsideWindow

    w = _ego_window()
    xy0 = np.array([[-3.1, -2 * W]])
    out = OutsideWindow(np.array([572]), xy0, xy0[:, None] + np.array([16.0, 0.0]) * T[None, :, None],
                        np.array([[4.5, 1.8]]))
    plans = np.stack([_plan(0.0), _plan(-W), _plan(W)])
    pred = {"cv": plans[:, None]}  # (K, 1, 25, 2): the window holds the ego alone
    off = predicted_safety(w, plans, pred, out)["cv"]
    on = predicted_safety(w, plans, pred, out, entrants=(W, 3.0))["cv"]
    assert [r.collided for r in off] == [False, False, False]
    assert [r.collided for r in on] == [False, True, False]
    assert on[1].at_fault_collision  # forced by `_entrants_at_fault`: equal lateral speeds leave fault to rounding
    for k in (0, 2):  # the other plans are scored exactly as without the check
        assert on[k].min_ttc_s == off[k].min_ttc_s and on[k].min_gap_m == off[k].min_gap_m


def test_scenario_entrant_check_defaults_off_and_keeps_the_hash():
    from epgsim.scenario import ScenarioError

    base = {"name": "t", "backend": "sumo"}
    assert parse_scenario(base).scoring.entrant_check is False
    assert parse_scenario({**base, "scoring": {"entrant_check": False}}).content_hash() == parse_scenario(base).content_hash()
    with pytest.raises(ScenarioError) as e:
        parse_scenario({**base, "scoring": {"entrant_check": "sometimes"}}, "x.yaml")
    assert any(m.startswith("scoring.entrant_check:") for m in e.value.errors)


@pytest.mark.slow
def test_counterfactual_step_hands_the_check_its_lane_width_and_duration(monkeypatch):
    from backend_checks import WIRING, predicted_safety_arguments

    plans = [{"name": "keep", "kind": "keep"}, {"name": "change_left", "kind": "change_left"}]
    scenarios = [parse_scenario({**WIRING, "plans": plans, "road": {**WIRING["road"], "lane_width_m": 3.5},
                                 "traffic": {**WIRING["traffic"], "behaviour": {"lane_change_duration_s": 2.5}},
                                 "scoring": {"entrant_check": flag}}) for flag in (False, True)]
    assert predicted_safety_arguments(monkeypatch, scenarios, 6, "entrants") == [None, (3.5, 2.5)]
