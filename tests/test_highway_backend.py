"""highway-env backend on a small straight road (3 lanes, moderate traffic): determinism, exact
branching, reaction of the follower, vehicle classes, the world frame, the ego's lane change,
the on-ramp, and the fast Road against highway-env's stock one."""

import math

import numpy as np
import pytest
from backend_checks import follower_of_ego, max_diff, play

from epgsim.scenario import parse_scenario
from epgsim.sim.base import KEEP, Backend, Category, EgoCommand
from epgsim.sim.ego import RoadGeometry
from epgsim.sim.highway import HighwayBackend

BASE = {
    "name": "tiny-hw", "backend": "highway_env",
    "road": {"lanes": 3, "length_m": 2000},
    "traffic": {"preset": "moderate", "warmup_s": 4, "mix": {"car": 0.8, "truck": 0.15, "motorcycle": 0.05}},
    "ego": {"lane": 1, "start_x_m": 800},
}
SCENARIO = parse_scenario(BASE)
ARRAYS = ("ids", "category", "xy", "velocity", "heading", "size", "lane", "collisions", "teleports")


def scenario(**changes):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for key, value in changes.items():
        data[key] = {**data[key], **value} if isinstance(value, dict) else value
    return parse_scenario(data)








@pytest.fixture(scope="module")
def env():
    b = HighwayBackend(SCENARIO)
    b.reset(3)
    play(b, [KEEP] * 10)
    yield b
    b.close()


@pytest.mark.slow
def test_protocol_and_first_scene():
    b = HighwayBackend(SCENARIO)
    assert isinstance(b, Backend) and b.name == "highway_env"
    s = b.reset(1)
    assert s.t == 0.0 and s.ego_id == 0 and s.ids[0] == 0
    assert np.all(np.diff(s.ids) > 0)
    assert 15 <= len(s) == b.vehicle_count <= 60
    e = s.ego_index
    assert s.xy[e, 1] == RoadGeometry(3, 3.7).lane_center_y(1) and s.lane[e] == 1
    assert s.collisions.shape == (0, 2) and s.teleports.shape == (0,)
    n = b.vehicle_count
    b.bare_step()
    assert b.vehicle_count == n
    b.close()


@pytest.mark.slow
def test_determinism_same_seed_same_scenes():
    runs = []
    for _ in range(2):
        b = HighwayBackend(SCENARIO)
        runs.append([b.reset(7)] + play(b, [KEEP] * 25))
        b.close()
    for sa, sb in zip(*runs):
        assert sa.t == sb.t
        for name in ARRAYS:
            assert np.array_equal(getattr(sa, name), getattr(sb, name)), name
    other = HighwayBackend(SCENARIO)
    assert not np.array_equal(other.reset(8).xy, runs[0][0].xy)
    other.close()


@pytest.mark.slow
def test_exact_and_independent_branching(env):
    base = env.branch()  # leave the fixture as it is for the other tests
    b1, b2 = base.branch(), base.branch()
    cmds = ([EgoCommand(acceleration=-1.0)] * 8 + [EgoCommand(acceleration=0.5, lane_change=1)]
            + [EgoCommand(acceleration=0.5)] * 10 + [KEEP] * 6)
    r1 = play(b1, cmds[:12])
    play(base, [KEEP] * 5)  # stepping the original in between changes neither branch
    r1 += play(b1, cmds[12:])
    r2 = play(b2, cmds)
    assert max_diff(r1, r2) == 0.0
    b3 = b1.branch()  # a branch of a branch is exact too
    assert max_diff(play(b3, [KEEP] * 5), play(b1, [KEEP] * 5)) == 0.0
    # different commands, different futures for the follower
    fid = follower_of_ego(env.branch().step(KEEP))
    brake, keep = env.branch(), env.branch()
    sb = play(brake, [EgoCommand(acceleration=-2.0)] * 10)[-1]
    sk = play(keep, [KEEP] * 10)[-1]
    assert not np.array_equal(sb.xy[sb.index_of(fid)], sk.xy[sk.index_of(fid)])
    for b in (base, b1, b2, b3, brake, keep):
        b.close()


@pytest.mark.slow
def test_follower_reacts_to_braking(env):
    fid = follower_of_ego(env.branch().step(KEEP))
    brake, keep = env.branch(), env.branch()
    sb = play(brake, [EgoCommand(acceleration=-2.0)] * 25)[-1]
    sk = play(keep, [EgoCommand(acceleration=0.0)] * 25)[-1]
    x_brake, x_keep = sb.xy[sb.index_of(fid), 0], sk.xy[sk.index_of(fid), 0]
    assert x_keep - x_brake >= 5.0
    e = sb.ego_index
    assert sb.speed[e] == pytest.approx(sk.speed[sk.ego_index] - 10.0, abs=1e-9)
    assert len(sb.collisions) == 0


def test_vehicle_classes_and_no_overlap_at_start():
    b = HighwayBackend(scenario(traffic={"warmup_s": 0, "mix": {"car": 0.6, "truck": 0.3, "motorcycle": 0.1}}))
    s = b.reset(2)
    cat, size = s.category, s.size
    trucks, motos, cars = cat == Category.TRUCK, cat == Category.MOTORCYCLE, cat == Category.CAR
    assert trucks.sum() >= 2 and motos.sum() >= 1 and cars.sum() >= 5
    assert np.all((size[trucks, 0] >= 12.0) & (size[trucks, 0] <= 16.0)) and np.all(size[trucks, 1] == 2.5)
    assert np.allclose(size[motos], [2.2, 0.8])
    others = cars & (s.ids != 0)
    assert np.all((size[others, 0] >= 4.5) & (size[others, 0] <= 5.0))
    assert np.all((size[others, 1] >= 1.8) & (size[others, 1] <= 1.9))
    # sizes live on each highway-env vehicle (class attributes are 5 x 2 m), diagonal updated
    for v in b.road.vehicles:
        k = s.index_of(v.vid)
        assert (v.LENGTH, v.WIDTH) == tuple(size[k])
        assert v.diagonal == pytest.approx(math.hypot(v.LENGTH, v.WIDTH))
    # no two axis-aligned footprints overlap (all headings are 0 at t = 0)
    lo, hi = s.xy - s.size / 2, s.xy + s.size / 2
    overlap = (lo[:, None, 0] < hi[None, :, 0]) & (lo[None, :, 0] < hi[:, None, 0])
    overlap &= (lo[:, None, 1] < hi[None, :, 1]) & (lo[None, :, 1] < hi[:, None, 1])
    np.fill_diagonal(overlap, False)
    assert not overlap.any()
    # followers and leaders around the ego
    e = s.ego_index
    same = (s.lane == s.lane[e]) & (s.ids != 0)
    assert (s.xy[same, 0] < s.xy[e, 0]).any() and (s.xy[same, 0] > s.xy[e, 0]).any()
    b.close()


def test_world_frame_conversion(env):
    b = env.branch()
    s = b.step(KEEP)
    W, n = 3.7, 3
    assert np.all((s.xy[:, 1] > 0) & (s.xy[:, 1] < n * W))
    assert np.array_equal(s.lane, RoadGeometry(n, W).lane_of_y(s.xy[:, 1]))
    for v in b.road.vehicles:  # highway-env: y to the right, lane 0 leftmost
        if v.vid == 0:
            continue
        k = s.index_of(v.vid)
        assert s.xy[k, 0] == v.position[0] and s.xy[k, 1] == n * W - v.position[1]
        assert s.heading[k] == -v.heading
        assert s.velocity[k, 1] == pytest.approx(-v.velocity[1], abs=1e-12)
        assert s.lane[k] == v.lane_index[2]  # the lane numbers of both frames agree
    b.close()


@pytest.mark.slow
def test_ego_lane_change_is_smooth():
    b = HighwayBackend(SCENARIO)
    geo = RoadGeometry(3, 3.7)
    s0 = b.reset(5)
    scenes = play(b, [EgoCommand(acceleration=0.0, lane_change=1, lane_change_s=3.0)]
                  + [EgoCommand(acceleration=0.0)] * 19)
    y = np.array([s0.xy[s0.ego_index, 1]] + [s.xy[s.ego_index, 1] for s in scenes])
    assert np.all(np.diff(y) >= 0.0)  # to the left: y grows, monotone
    assert np.max(np.diff(y)) < 0.5  # no jumps (3.7 m in 15 steps, quintic peak ~0.46 m/step)
    assert y[15] == pytest.approx(geo.lane_center_y(0), abs=1e-9)  # reached in lane_change_s
    assert np.all(y[15:] == y[15])
    assert scenes[14].lane[scenes[14].ego_index] == 0
    mid = scenes[7]
    assert mid.heading[mid.ego_index] > 0 and mid.velocity[mid.ego_index, 1] > 0
    ego = b.ego_vehicle  # the highway-env vehicle is posed where the ego state says
    assert ego.position[1] == pytest.approx(3 * 3.7 - y[-1], abs=1e-12)
    assert ego.lane_index[2] == 0
    b.close()


@pytest.mark.slow
def test_onramp_geometry_and_merging():
    s = scenario(road={"type": "onramp", "lanes": 3, "length_m": 1200,
                       "ramp": {"merge_x_m": 300, "accel_lane_length_m": 150, "demand_vph": 900}},
                 traffic={"demand_vph_per_lane": [1300, 1300, 1300], "warmup_s": 0},
                 ego={"lane": 0, "start_x_m": 350})
    b = HighwayBackend(s)
    first = b.reset(1)
    ramp = first.lane == 3
    assert ramp.any() and np.all((first.xy[ramp, 1] > -3.7) & (first.xy[ramp, 1] < 0.0))
    seen, merged = set(first.ids[ramp].tolist()), set()
    for scene in play(b, [EgoCommand(target_speed=12.0, follow_leader=True)] * 60):
        assert len(scene.collisions) == 0
        seen |= set(scene.ids[scene.lane == 3].tolist())
        merged |= seen & set(scene.ids[scene.lane == 2].tolist())
    assert merged
    b.close()


@pytest.mark.slow
def test_fast_road_matches_stock_road():
    small = scenario(traffic={"warmup_s": 1})
    runs = []
    for fast in (True, False):
        b = HighwayBackend(small, fast_road=fast)
        runs.append([b.reset(4)] + play(b, [KEEP] * 6 + [EgoCommand(acceleration=-3.0, lane_change=-1)] * 8))
        b.close()
    assert max_diff(*runs) == 0.0
