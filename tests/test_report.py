"""`epgsim.report`'s choice of the decision the run's what-if figure and table show."""

from types import SimpleNamespace

import numpy as np
import pytest

from epgsim.report import typical_decision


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
    from epgsim.report import counterfactual_errors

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
    from epgsim.report import counterfactual_by_plan_table

    table = counterfactual_by_plan_table({"m": c})
    assert table.splitlines()[1].split() == ["keep", "0.25", "-"]
    assert table.splitlines()[2].split() == ["decelerate", "0.10", "0.50"]
