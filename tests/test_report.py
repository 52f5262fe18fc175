"""`epgsim.closedloop.report`'s choice of the decision the run's what-if figure and table show."""

from types import SimpleNamespace

import numpy as np
import pytest

from epgsim.closedloop.report import typical_decision


def _decision(t_s: float, neighbour_x_m: float, neighbour_lane: int, selectors=("epg_mgcn", "cv", "keep", "oracle")):
    history = np.zeros((2, 16, 2))
    history[1, -1, 0] = neighbour_x_m
    window = SimpleNamespace(history=history, history_valid=np.ones((2, 16), bool), lane=np.array([2, neighbour_lane]))
    return SimpleNamespace(t_s=t_s, selectors=selectors, window=window)


def test_typical_decision_prefers_a_follower_in_the_ego_lane():
    ds = [_decision(3, -10, 1), _decision(4, -10, 2), _decision(5, 10, 2), _decision(6, -10, 3), _decision(7, -5, 2)]
    # followers in the ego's lane (2) at 4 s and 7 s: the middle of those two is the second
    assert typical_decision(ds).t_s == 7
    # none in the ego's lane: any neighbour behind (3 s, 6 s)
    assert typical_decision([ds[0], ds[2], ds[3]]).t_s == 6
    # none behind at all: the middle of every decision
    assert typical_decision([ds[2], _decision(8, 4, 1), _decision(9, 3, 3)]).t_s == 8
    # only the first group's (or epg_mgcn's) decisions count
    other = _decision(10, -3, 2, selectors=("cv",))
    assert typical_decision([ds[0], other, ds[3]]).t_s == 6


def test_counterfactual_errors_per_plan_and_category_exact():
    """One decision, plans keep and decelerate; ego, a car 10 m behind, a truck 10 m ahead. Truly,
    decelerating pushes the car back 1 m and leaves the truck; the prediction moves the car back
    0.5 m and the truck forward 0.2 m, and errs by 0.5 m on the car under keep. The truck's last
    true point under decelerate is invalid; the ego's rows never count."""
    from epgsim.closedloop.report import counterfactual_errors

    history = np.zeros((3, 16, 2))
    history[1, :, 0], history[2, :, 0] = -10.0, 10.0
    window = SimpleNamespace(history=history, category=np.array([0, 0, 1], np.int8))
    true = np.zeros((2, 3, 25, 2))
    true[:, 1, :, 0], true[:, 2, :, 0] = -10.0, 10.0
    true[1, 1, :, 0] = -11.0
    pred = true.copy()
    pred[0, 1, :, 0] = -10.5
    pred[1, 2, :, 0] = 10.2
    pred[:, 0] += 7.0  # the ego's row: excluded
    valid = np.ones((2, 3, 25), bool)
    valid[1, 2, -1] = False
    d = SimpleNamespace(plan_names=("keep", "decelerate"), window=window, true=true, true_valid=valid,
                        predicted={"m": pred})
    c = counterfactual_errors([d])["m"]
    assert c["ade"] == pytest.approx((25 * 0.5 + 24 * 0.2) / 99)
    assert c["fde"] == pytest.approx(0.5 / 3)
    assert c["ade_by_category"] == {"car": pytest.approx(0.25), "truck": pytest.approx(0.2 * 24 / 49)}
    assert c["fde_by_category"] == {"car": pytest.approx(0.25), "truck": pytest.approx(0.0)}
    # the effect: |(-0.5) - (-1)| = 0.5 m on the car (true 1 m), |0.2 - 0| on the truck (true 0)
    assert c["plan_effect_error"] == pytest.approx((25 * 0.5 + 24 * 0.2) / 49)
    assert c["true_plan_effect"] == pytest.approx(25 / 49)
    assert c["plan_effect_error_behind"] == pytest.approx(0.5) and c["true_plan_effect_behind"] == pytest.approx(1.0)
    car, truck = c["plan_effect_by_category"]["car"], c["plan_effect_by_category"]["truck"]
    assert car == {"error": pytest.approx(0.5), "true_effect": pytest.approx(1.0), "error_behind": pytest.approx(0.5),
                   "true_effect_behind": pytest.approx(1.0)}
    assert truck["error"] == pytest.approx(0.2) and truck["true_effect"] == 0.0
    assert np.isnan(truck["error_behind"]) and "motorcycle" not in c["plan_effect_by_category"]
    assert c["by_plan"]["keep"] == {"ade": pytest.approx(0.25), "fde": pytest.approx(0.25)}
    dec = c["by_plan"]["decelerate"]
    assert dec["ade"] == pytest.approx(0.2 * 24 / 49) and dec["fde"] == pytest.approx(0.0)
    assert dec["plan_effect_error"] == c["plan_effect_error"] and dec["true_plan_effect_behind"] == pytest.approx(1.0)
    from epgsim.closedloop.report import counterfactual_by_plan_table

    table = counterfactual_by_plan_table({"m": c})
    assert table.splitlines()[1].split() == ["keep", "0.25", "ref"]
    assert table.splitlines()[2].split() == ["decelerate", "0.10", "0.50"]


def test_selector_outcomes_exact():
    """Two selectors' main lines of 11 steps (2 s) and three decisions. keep drives at 10 m/s
    behind a car 30 m ahead at 10 m/s (gap 25 m) and records a collision of its ego with car 7
    in two steps (one pair) and one of two other cars (not the ego's); oracle drives at 12 m/s
    behind the same car (the gap shrinks to 21 m)."""
    from epgsim.closedloop.report import selector_outcomes
    from epgsim.sim.base import Scene

    def scenes(v_ego, hits):
        out = []
        for k in range(11):
            t = 0.2 * k
            out.append(Scene(t=t, ids=np.array([0, 7]), category=np.zeros(2, np.int8),
                             xy=np.array([[v_ego * t, 1.85], [30.0 + 10.0 * t, 1.85]]),
                             velocity=np.array([[v_ego, 0.0], [10.0, 0.0]]), heading=np.zeros(2),
                             size=np.array([[5.0, 2.0], [5.0, 2.0]]), lane=np.zeros(2, np.int16),
                             collisions=np.array(hits.get(k, np.zeros((0, 2))), np.int64).reshape(-1, 2)))
        return out

    def dec(sels, true_scores, true_ttc, collided=(False, False)):
        safety = [SimpleNamespace(min_ttc_s=t, collided=c) for t, c in zip(true_ttc, collided)]
        return SimpleNamespace(selectors=sels, plan_names=("keep", "decelerate"), safety={"true": safety},
                               scores={"true": np.array(true_scores)},
                               chosen={s: ("keep" if s == "keep" else "decelerate") for s in sels})

    ds = [dec(("keep", "oracle"), [0.2, 0.9], [0.5, 3.0]),  # keep: a TTC violation a safe plan avoided
          dec(("keep",), [0.4, 0.6], [0.8, 0.7]),  # keep: a violation no plan avoided
          dec(("oracle",), [0.1, 0.3], [2.0, 4.0])]
    run = SimpleNamespace(decisions=ds, trajectories={"keep": scenes(10.0, {3: [[0, 7]], 4: [[7, 0]], 5: [[3, 7]]}),
                                                      "oracle": scenes(12.0, {})})
    o = selector_outcomes(run)
    k, best = o["keep"].to_dict(), o["oracle"].to_dict()
    assert (k["collisions"], k["ttc_violations"], k["ttc_violations_avoidable"], k["decisions"]) == (1, 2, 1, 2)
    assert k["min_gap_m"] == pytest.approx(25.0) and k["progress_m"] == pytest.approx(20.0)
    # keep's choices lost 0.7 and 0.2 of true score against the oracle's
    assert k["regret"] == 1.0 and k["regret_score"] == pytest.approx(0.45)
    assert (best["collisions"], best["ttc_violations"], best["regret"], best["regret_score"]) == (0, 0, 0.0, 0.0)
    assert best["min_gap_m"] == pytest.approx(21.0) and best["progress_m"] == pytest.approx(24.0)
    assert best["comfort"]["comfortable"] and best["comfort"]["lon_acc_max"] == pytest.approx(0.0, abs=1e-9)
