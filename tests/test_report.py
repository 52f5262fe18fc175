"""`epgsim.report`'s choice of the decision the run's what-if figure and table show."""

from types import SimpleNamespace

import numpy as np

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
