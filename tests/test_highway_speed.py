"""What makes highway-env's closed loop fast without changing its motion: the collision checks
that `FastRoad` skips (`_separated`) are those highway-env's own test answers "apart" for, the
fast road equals the stock one on an on-ramp (the end-of-ramp obstacle, merging), and branches
played in forked children (`ForkedCopyRunner`) equal those played here, snapshots included."""

import numpy as np
import pytest
from backend_checks import max_diff, play
from highway_env import utils as hw_utils

from epgsim.branching import BranchRunner, make_runner
from epgsim.branching.copies import ForkedCopyRunner
from epgsim.scenario import parse_scenario
from epgsim.sim.base import KEEP, EgoCommand
from epgsim.sim.highway import HighwayBackend
from epgsim.sim.highway.road import _separated

ONRAMP = {
    "name": "tiny-hw-ramp", "backend": "highway_env",
    "road": {"type": "onramp", "lanes": 3, "length_m": 1200,
             "ramp": {"merge_x_m": 300, "accel_lane_length_m": 150, "demand_vph": 900}},
    "traffic": {"demand_vph_per_lane": [1700, 1700, 1700], "warmup_s": 1},
    "ego": {"lane": 2, "start_x_m": 330},
}


class _Box:
    """A footprint as highway-env's vehicles have it (what `_separated` and the test read)."""

    def __init__(self, x, y, heading, speed, length=5.0, width=2.0):
        self.position = np.array([x, y], float)
        self.heading, self.speed, self.LENGTH, self.WIDTH = heading, speed, length, width

    @property
    def direction(self):
        return np.array([np.cos(self.heading), np.sin(self.heading)])

    def polygon(self):
        c, s = np.cos(self.heading), np.sin(self.heading)
        corners = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1], [-1, -1]]) * [self.LENGTH / 2, self.WIDTH / 2]
        return corners @ np.array([[c, s], [-s, c]]) + self.position


def test_separated_side_by_side_cars_and_not_touching_ones():
    dt = 1 / 15
    boxes = [_Box(100.0, 1.85, 0.0, 20.0), _Box(101.0, 5.55, 0.0, 20.0),  # adjacent lanes: 1.7 m apart
             _Box(104.9, 1.85, 0.0, 20.0),  # 0.1 m ahead of the first: not clear once it has moved
             _Box(100.5, 3.8, 0.3, 20.0)]  # changing lanes across the first one's side
    i, j = np.array([0, 0, 0]), np.array([1, 2, 3])
    assert _separated(boxes, i, j, dt).tolist() == [True, False, False]


def test_separated_pairs_are_apart_for_highway_envs_own_test():
    rng = np.random.default_rng(5)
    dt = 1 / 15
    boxes = [_Box(rng.uniform(0, 30), rng.uniform(0, 12), rng.normal(0, 0.15), rng.uniform(0, 30),
                  rng.uniform(2, 16), rng.uniform(0.8, 2.5)) for _ in range(120)]
    i, j = np.triu_indices(len(boxes), 1)
    sep = _separated(boxes, i, j, dt)
    assert 0.2 < sep.mean() < 0.99  # both kinds occur
    for a, b in zip(i[sep].tolist(), j[sep].tolist()):
        A, B = boxes[a], boxes[b]
        got = hw_utils.are_polygons_intersecting(A.polygon(), B.polygon(), A.speed * A.direction * dt,
                                                 B.speed * B.direction * dt)
        assert got[:2] == (False, False) and got[2] is None


@pytest.mark.slow
def test_fast_road_matches_stock_road_on_an_onramp():
    s = parse_scenario(ONRAMP)
    runs = []
    for fast in (True, False):
        b = HighwayBackend(s, fast_road=fast)
        runs.append([b.reset(2)] + play(b, [KEEP] * 10 + [EgoCommand(acceleration=-2.0, lane_change=-1)] * 15))
        b.close()
    assert max_diff(*runs) == 0.0


def _scenes_equal(a, b) -> bool:
    return len(a) == len(b) and all(np.array_equal(x.ids, y.ids) and np.array_equal(x.xy, y.xy)
                                    and np.array_equal(x.velocity, y.velocity) for x, y in zip(a, b))


def test_branches_in_workers_equal_branches_played_here():
    assert isinstance(make_runner(2, forks_live=False), ForkedCopyRunner)
    assert type(make_runner(1, forks_live=False)) is BranchRunner
    s = parse_scenario({**ONRAMP, "traffic": {**ONRAMP["traffic"], "warmup_s": 0}})
    b = HighwayBackend(s)
    first = b.reset(3)
    plans = [[KEEP] * 6, [EgoCommand(acceleration=-2.0)] * 6, [EgoCommand(lane_change=-1)] * 6]
    snaps = [2, None, 3]
    here = BranchRunner().submit_group([b.branch() for _ in plans], plans, snaps)
    with ForkedCopyRunner(2) as runner:
        reset = runner.reset(HighwayBackend(s), 3)  # warmed up in the first worker
        assert _scenes_equal([reset.result()], [first])
        assert _scenes_equal(play(reset.handle(), [KEEP] * 3), play(b.branch(), [KEEP] * 3))
        there = runner.submit_group([b.branch() for _ in plans], plans, snaps)
        for p, q, n in zip(here, there, snaps):
            assert _scenes_equal(p.result(), q.result())
            if n is None:
                assert q.snapshot() is None
                continue
            more = [EgoCommand(acceleration=1.0)] * 3
            assert _scenes_equal(play(p.snapshot(), more), play(q.snapshot(), more))  # the main line goes on alike
    b.close()
