"""Calibration (`epgsim.calibrate`): the objective on hand-built reports, and a search that
recovers a known parameter of a synthetic reference."""

import math

import pytest

from epgsim import realism as R
from epgsim.calibrate import CV_WEIGHT, MISSING, calibrate, objective, with_behaviour
from epgsim.scenario import parse_scenario


def _report(w: dict, cv_syn: float, cv_real: float) -> dict:
    return {"wasserstein": w, "predictability": {"cv_ade": {"synthetic": cv_syn, "real": cv_real}}}


def test_the_objective_weighs_each_distance_by_its_scale_and_counts_missing_ones():
    w = {"speed": 1.0, "acceleration": 0.25, "time_headway": 0.5, "space_headway": 10.0, "lane_change_rate": 0.5}
    assert objective(_report(w, 1.1, 1.0)) == pytest.approx(1.0 + 0.5 + 1.0 + 2.0 + 0.5 + CV_WEIGHT * 0.1)
    assert objective(_report({**w, "speed": math.nan}, 1.0, 1.0)) == pytest.approx(MISSING + 0.5 + 1.0 + 2.0 + 0.5)


TINY = {"name": "tiny", "backend": "sumo", "duration_s": 40,
        "road": {"type": "straight", "lanes": 3, "length_m": 1500, "speed_limit_mps": 25.0},
        "traffic": {"preset": "free", "warmup_s": 40, "behaviour": {"speed_factor_mean": 1.0, "imperfection": 0.3}},
        "ego": {"lane": 1, "start_x_m": 600}}


@pytest.mark.slow
def test_a_known_desired_speed_is_recovered_from_a_synthetic_reference():
    """Reference: the scenario with speed_factor_mean 0.75 (drivers want 18.75 m/s); the search
    starts from 1.0 and must land within 0.08 of 0.75 in 10 trials."""
    s = parse_scenario(TINY)
    truth = with_behaviour(s, {"speed_factor_mean": 0.75})
    ref = R.traffic_samples(R.scenario_windows(truth, 1, 100), s.road.lane_width_m)
    result = calibrate(s, ref, None, trials=10, episodes=1, seed=3, params=("speed_factor_mean",), log=lambda m: None)
    assert result.trials[0]["speed_factor_mean"] == 1.0  # the scenario's own value is trial 0
    assert abs(result.best["speed_factor_mean"] - 0.75) <= 0.08, result.best
    assert result.best_objective < result.trials[0]["objective"]
    after = result.reports["after_calibration_part"]["wasserstein"]["speed"]
    assert after < result.reports["before_calibration_part"]["wasserstein"]["speed"]
