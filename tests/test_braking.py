"""The braking-leader check (`epgsim.evaluate.braking`) on hand-built motions with exact values."""

import numpy as np
import pytest

from epgsim.evaluate.braking import braking_bound, hold_to_braking, observed_motion
from epgsim.scenario import parse_scenario

DT = 0.2


def _history(x_of_t, n: int = 16) -> np.ndarray:
    """(N, n, 2) local positions at t = -(n-1)*0.2 ... 0 s: x from the functions, y = 0."""
    t = DT * np.arange(-(n - 1), 1)
    return np.stack([np.stack([f(t), np.zeros_like(t)], -1) for f in x_of_t])


def test_observed_motion_recovers_a_constant_deceleration_exactly():
    hist = _history([lambda t: 20.0 + 10.0 * t - 1.0 * t ** 2,  # v0 10 m/s, a -2 m/s^2 at t = 0
                     lambda t: -5.0 + 3.0 * t])
    valid = np.ones(hist.shape[:2], bool)
    valid[1, -3] = False  # one of agent 1's last 6 steps missing: no estimate
    v0, a, ok = observed_motion(hist, valid, DT)
    assert ok.tolist() == [True, False]
    assert v0[0] == pytest.approx(10.0) and a[0] == pytest.approx(-2.0)
    assert v0[1] == 0.0 and a[1] == 0.0
    # only the last 6 steps count: an older history of another motion changes nothing
    hist2 = hist.copy()
    hist2[0, :10, 0] = 0.0
    v2, a2, _ = observed_motion(hist2, np.ones(hist.shape[:2], bool), DT)
    assert v2[0] == pytest.approx(10.0) and a2[0] == pytest.approx(-2.0)


def test_braking_bound_stops_and_stays():
    x = braking_bound(np.array([0.0, 7.0]), np.array([4.0, 0.0]), np.array([-2.0, -3.0]), 25, DT)
    # from 4 m/s at -2 m/s^2: stopped after 2 s at 4 m, and stays there
    assert x[0, 4] == pytest.approx(4.0 * 1.0 - 1.0)  # t = 1 s: 3 m
    assert x[0, 9] == pytest.approx(4.0) and x[0, -1] == pytest.approx(4.0)
    assert np.all(np.diff(x[0]) >= 0)
    np.testing.assert_allclose(x[1], 7.0)  # standing still: stays


def test_hold_to_braking_changes_only_braking_agents_ahead():
    """Ego (agent 0) at the origin; agent 1 braking 20 m ahead; agent 2 braking 15 m behind;
    agent 3 ahead at constant speed; agent 4 braking ahead but forecast stopped already."""
    hist = _history([lambda t: 10.0 * t,
                     lambda t: 20.0 + 10.0 * t - t ** 2,
                     lambda t: -15.0 + 10.0 * t - t ** 2,
                     lambda t: 30.0 + 10.0 * t,
                     lambda t: 10.0 + 5.0 * t - 2.0 * t ** 2])
    valid = np.ones(hist.shape[:2], bool)
    t = DT * np.arange(1, 26)
    cv = hist[:, -1:, :] + np.stack([np.array([10.0, 10.0, 10.0, 10.0, 5.0])[:, None] * t, 0.3 * t[None].repeat(5, 0)], -1)
    future = np.stack([cv, cv])  # K = 2 plans
    future[:, 4, :, 0] = 10.0  # agent 4 forecast to stand still
    out = hold_to_braking(hist, valid, future, DT)
    # agent 1: from 10 m/s at -2 m/s^2, stopped after 5 s at 20 + 25 = 45 m
    np.testing.assert_allclose(out[:, 1, :, 0], np.broadcast_to(20.0 + 10.0 * t - t ** 2, (2, 25)), atol=1e-9)
    np.testing.assert_allclose(out[:, 1, :, 1], future[:, 1, :, 1])  # y as forecast
    for j in (0, 2, 3, 4):  # the ego, an agent behind, one not braking, one forecast slower
        np.testing.assert_array_equal(out[:, j], future[:, j])
    assert out is not future and np.array_equal(future[:, 1, :, 0], cv[1, :, 0][None].repeat(2, 0))


def test_hold_to_braking_threshold_and_deceleration_clip():
    """Agents ahead braking at 0.4 m/s^2 (under the 0.5 m/s^2 threshold: unchanged), 0.6 m/s^2
    (held) and 12 m/s^2 (held at the 9 m/s^2 clip)."""
    hist = _history([lambda t: 10.0 * t,
                     lambda t: 20.0 + 10.0 * t - 0.2 * t ** 2,
                     lambda t: 30.0 + 10.0 * t - 0.3 * t ** 2,
                     lambda t: 40.0 + 20.0 * t - 6.0 * t ** 2])
    t = DT * np.arange(1, 26)
    v0 = np.array([10.0, 10.0, 10.0, 20.0])
    cv = hist[:, -1:, :] + np.stack([v0[:, None] * t, np.zeros((4, 25))], -1)
    out = hold_to_braking(hist, np.ones(hist.shape[:2], bool), cv[None], DT)[0]
    np.testing.assert_array_equal(out[1], cv[1])
    np.testing.assert_allclose(out[2, :, 0], 30.0 + 10.0 * t - 0.3 * t ** 2)
    t_stop = 20.0 / 9.0
    tt = np.minimum(t, t_stop)
    np.testing.assert_allclose(out[3, :, 0], 40.0 + 20.0 * tt - 4.5 * tt ** 2)


@pytest.mark.slow
def test_closed_loop_passes_the_scenario_braking_check(monkeypatch):
    """`start_counterfactual_step` hands ``scoring.braking_check`` to the predicted safety."""
    from backend_checks import WIRING, predicted_safety_arguments

    plans = [{"name": "keep", "kind": "keep"}, {"name": "decelerate", "kind": "decelerate"}]
    scenarios = [parse_scenario({**WIRING, "plans": plans, "scoring": {"braking_check": flag}}) for flag in (False, True)]
    assert predicted_safety_arguments(monkeypatch, scenarios, 5, "braking_check") == [False, True]


def test_predicted_safety_with_the_braking_check_sees_the_rear_end():
    """Ego at 10 m/s keeping its speed; the leader 15 m ahead (centres; 4 m cars) at 10 m/s,
    braking at 2 m/s^2. A constant-velocity forecast keeps the 11 m bumper gap; held to its
    braking, the leader is hit when 11 - t^2 = 0, at t = 3.32 s."""
    from epgsim.closedloop import predicted_safety
    from epgsim.data.windows import Window

    hist = _history([lambda t: 10.0 * t, lambda t: 15.0 + 10.0 * t - t ** 2])
    t = DT * np.arange(1, 26)
    plan = np.stack([10.0 * t, np.zeros(25)], -1)[None]  # (K=1, 25, 2)
    leader_cv = np.stack([15.0 + 10.0 * t, np.zeros(25)], -1)
    pred = {"cv": np.stack([plan[0], leader_cv])[None]}  # (1, 2, 25, 2)
    w = Window(history=hist, history_valid=np.ones((2, 16), bool), future=np.zeros((2, 25, 2)),
               future_valid=np.zeros((2, 25), bool), category=np.zeros(2, np.int8), ids=np.array([0, 1]),
               size=np.tile([4.0, 2.0], (2, 1)), lane=np.zeros(2, np.int16), ego_plan=np.zeros((25, 2)),
               origin=np.zeros(2), heading_rad=0.0, t_s=3.0, kind="planned", frame=15, scene_id="", source="loop")
    off = predicted_safety(w, plan, pred)["cv"][0]
    assert not off.collided and off.min_gap_m == pytest.approx(11.0)
    on = predicted_safety(w, plan, pred, braking_check=True)["cv"][0]
    assert on.collided and on.at_fault_collision and on.min_ttc_s == 0.0
    assert on.collision_time_s == pytest.approx(3.4)  # the first 0.2 s step past 3.32 s
    assert pred["cv"][0, 1, -1, 0] == pytest.approx(65.0)  # the forecast itself is unchanged


def test_scenario_braking_check_defaults_on_and_is_validated():
    from epgsim.scenario import ScenarioError

    assert parse_scenario({"name": "t", "backend": "sumo"}).scoring.braking_check is True
    off = parse_scenario({"name": "t", "backend": "sumo", "scoring": {"braking_check": False}})
    assert off.scoring.braking_check is False
    with pytest.raises(ScenarioError, match="scoring.braking_check"):
        parse_scenario({"name": "t", "backend": "sumo", "scoring": {"braking_check": "sometimes"}})
