import numpy as np
import pytest

from epgsim.sim.base import EgoCommand, Scene
from epgsim.sim.ego import EgoLimits, EgoState, RoadGeometry, leader_gap, step_ego

ROAD = RoadGeometry(n_lanes=3, lane_width_m=4.0)
LIM = EgoLimits(accel_max_mps2=2.0, decel_max_mps2=4.0)


def scene_with_leader(dx: float, v_lead: float) -> Scene:
    return Scene(
        t=0.0, ids=np.array([0, 1]), category=np.zeros(2, np.int8),
        xy=np.array([[0.0, 6.0], [dx, 6.0]]), velocity=np.array([[20.0, 0.0], [v_lead, 0.0]]),
        heading=np.zeros(2), size=np.array([[5.0, 2.0], [5.0, 2.0]]), lane=np.array([1, 1], np.int16),
    )


def test_lane_geometry():
    assert ROAD.lane_center_y(0) == 10.0 and ROAD.lane_center_y(2) == 2.0 and ROAD.lane_center_y(3) == -2.0
    assert ROAD.lane_of_y(np.array([11.9, 6.0, 0.1, -1.0])).tolist() == [0, 1, 2, 3]


def test_constant_acceleration_exact():
    e = EgoState(x_m=0.0, y_m=6.0, speed_mps=10.0, lane=1)
    states = step_ego(e, EgoCommand(acceleration=1.0), LIM, ROAD, None, substeps=2)
    assert states[-1].speed_mps == pytest.approx(10.2)
    assert states[-1].x_m == pytest.approx(10.0 * 0.2 + 0.5 * 0.2**2)


def test_comfort_clip_and_no_reverse():
    e = EgoState(x_m=0.0, y_m=6.0, speed_mps=0.5, lane=1)
    s = step_ego(e, EgoCommand(acceleration=-9.0), LIM, ROAD, None, substeps=2)[-1]
    assert s.accel_mps2 == -4.0 and s.speed_mps == 0.0
    assert s.x_m == pytest.approx(0.5 * 0.125 / 2)  # stops after 0.125 s


def test_lane_change_left_is_smooth_and_exact():
    e = EgoState(x_m=0.0, y_m=ROAD.lane_center_y(1), speed_mps=20.0, lane=1)
    ys = []
    cmd = EgoCommand(acceleration=0.0, lane_change=+1, lane_change_s=2.0)
    for k in range(12):
        e = step_ego(e, cmd if k == 0 else EgoCommand(acceleration=0.0), LIM, ROAD, None, 2)[-1]
        ys.append(e.y_m)
    assert np.all(np.diff(ys) >= 0)
    assert ys[9] == ROAD.lane_center_y(0) and e.lane == 0 and not e.changing_lane
    assert ys[4] == pytest.approx((6.0 + 10.0) / 2)  # half-way at half time (quintic symmetry)
    assert max(np.diff(ys)) < 1.0  # no jump: at most 1 m per 0.2 s


def test_lane_change_off_road_ignored():
    e = EgoState(x_m=0.0, y_m=ROAD.lane_center_y(0), speed_mps=20.0, lane=0)
    s = step_ego(e, EgoCommand(lane_change=+1), LIM, ROAD, None, 2)[-1]
    assert s.lane == 0 and s.y_m == e.y_m


def test_leader_gap_bumper_to_bumper():
    gap, v = leader_gap(scene_with_leader(20.0, 15.0), 0.0, 6.0, 5.0, 2.0, 0)
    assert gap == 15.0 and v == 15.0


def test_follow_leader_brakes_for_slow_leader():
    e = EgoState(x_m=0.0, y_m=6.0, speed_mps=20.0, lane=1)
    a_free = e.acceleration_for(EgoCommand(target_speed=20.0), LIM, scene_with_leader(12.0, 5.0))
    a_follow = e.acceleration_for(EgoCommand(target_speed=20.0, follow_leader=True), LIM, scene_with_leader(12.0, 5.0))
    assert a_free == 0.0 and a_follow < -4.0


def test_keep_returns_to_cruise_speed_after_braking():
    """KEEP brakes behind a slow leader, then (leader gone) accelerates back to its cruise speed."""
    e = EgoState(x_m=0.0, y_m=6.0, speed_mps=20.0, lane=1)
    slow = scene_with_leader(15.0, 5.0)
    for _ in range(5):
        e = step_ego(e, EgoCommand(follow_leader=True), LIM, ROAD, slow, 2)[-1]
    assert e.speed_mps < 17.0
    for _ in range(50):
        e = step_ego(e, EgoCommand(follow_leader=True), LIM, ROAD, None, 2)[-1]
    assert e.speed_mps == pytest.approx(20.0, abs=0.05) and e.cruise_mps == 20.0
