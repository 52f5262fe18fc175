"""Hand-built scenes with hand-computed values for `epgsim.evaluate.safety` and `.scoring`."""

import math

import numpy as np
import pytest

from epgsim.evaluate import safety as S
from epgsim.evaluate.scoring import best_plan, plan_score, sub_scores

DT = 0.2
F = 25
T_FUT = DT * np.arange(1, F + 1)  # t0 + 0.2 ... t0 + 5 s
CAR = np.array([5.0, 2.0])


def line(x0, vx, y0=0.0, vy=0.0, t=T_FUT):
    return np.stack([x0 + vx * t, y0 + vy * t], -1)


def scene(ego_x0, ego_vx, other_x0, other_vx, other_y0=0.0):
    """Timeline with t0 prepended: ego (26, 2), others (1, 26, 2)."""
    t = DT * np.arange(F + 1)
    return line(ego_x0, ego_vx, t=t), line(other_x0, other_vx, other_y0, t=t)[None]


# ------------------------------------------------------------------ boxes


def test_overlap_needs_rotation():
    a = (np.zeros(2), 0.0, np.array([10.0, 1.0]))
    # a 10 x 1 box 3 m to the left: apart when parallel, crossing A when turned by 45 deg
    assert not S.oriented_box_overlap(*a, np.array([0.0, 3.0]), 0.0, np.array([10.0, 1.0]))
    assert S.oriented_box_overlap(*a, np.array([0.0, 3.0]), math.pi / 4, np.array([10.0, 1.0]))


def test_rotated_boxes_apart_though_their_aabbs_overlap():
    size = np.array([10.0, 1.0])
    b_xy = np.array([1.5, -1.5])  # 2.12 m across the common 45 deg axis: apart
    assert not S.oriented_box_overlap(np.zeros(2), math.pi / 4, size, b_xy, math.pi / 4, size)
    half = 5 * math.cos(math.pi / 4) + 0.5 * math.sin(math.pi / 4)  # AABB half-extent 3.89 m
    assert 1.5 < 2 * half  # the axis-aligned bounding boxes do overlap
    assert S.oriented_box_overlap(np.zeros(2), math.pi / 4, size, np.array([0.5, -0.5]), math.pi / 4, size)
    # only the turned box's own width axis separates these: its centre is 4.60 m across it,
    # the half-extents there add to 0.5 + 5.5 * sin(45 deg) = 4.39 m
    c = np.array([-3.0, 3.5])
    assert not S.oriented_box_overlap(np.zeros(2), 0.0, size, c, math.pi / 4, size)
    assert not S.oriented_box_overlap(c, math.pi / 4, size, np.zeros(2), 0.0, size)
    assert S.oriented_box_overlap(np.zeros(2), 0.0, size, c - np.array([0.0, 0.4]), math.pi / 4, size)


def test_overlap_vectorised_and_touching_is_apart():
    xy_b = np.array([[4.9, 0.0], [5.0, 0.0], [5.1, 0.0], [0.0, 1.9]])
    got = S.oriented_box_overlap(np.zeros(2), 0.0, CAR, xy_b, np.zeros(4), CAR)
    assert got.tolist() == [True, False, False, True]


# ------------------------------------------------------------------ closing on a slower leader


def test_closing_gap_ttc_and_collision():
    e, o = scene(0.0, 20.0, 30.0, 10.0)
    v = np.ones((1, F + 1), bool)
    gap = S.gap_profile(e, CAR, o, CAR[None], v)
    ttc = S.ttc_profile(e, CAR, o, CAR[None], v)
    assert gap[0, 0] == pytest.approx(25.0, abs=1e-6)  # 30 - 5
    assert ttc[0, 0] == pytest.approx(2.5, abs=1e-6)  # 25 / (20 - 10)
    assert ttc[0, 5] == pytest.approx(1.5, abs=1e-6)  # 1 s later
    # contact at t = 2.5 s; first overlapping step t = 2.6 s, i.e. timeline step 13
    assert S.collision(e, CAR, o, CAR[None], v) == (True, 13, 0)
    assert ttc[0, 13] == 0.0
    assert S.min_gap(e, CAR, o, CAR[None], v) < 0.0

    out = S.plan_safety(e[1:], CAR, o[:, 1:], CAR[None], v[:, 1:], ego_xy0=e[0], others_xy0=o[:, 0])
    assert out.collided and out.collision_step == 13 and out.collision_with == 0
    assert out.collision_time_s == pytest.approx(2.6)
    assert out.min_ttc_s == 0.0 and out.ttc_violation
    assert out.progress_m == pytest.approx(100.0)
    # without the current state the timeline starts at t0 + 0.2 s: same time, step 12
    out2 = S.plan_safety(e[1:], CAR, o[:, 1:], CAR[None], v[:, 1:])
    assert out2.collision_step == 12 and out2.collision_time_s == pytest.approx(2.6)


def test_ttc_ignores_agents_behind_and_parallel_lanes():
    e, o = scene(30.0, 10.0, 0.0, 20.0)  # a faster car closing from behind
    v = np.ones((1, F + 1), bool)
    # gap 25 m closing at 10 m/s: it would hit the ego's rear at 2.5 s, not counted
    assert np.isinf(S.ttc_profile(e, CAR, o, CAR[None], v)[0, :13]).all()
    assert S.ttc_profile(e, CAR, o, CAR[None], v, front_only=False)[0, 0] == pytest.approx(2.5, abs=1e-6)
    e, o = scene(0.0, 20.0, 30.0, 10.0, other_y0=3.5)  # the slower car is in the next lane
    assert S.min_ttc(e, CAR, o, CAR[None], v) == math.inf
    assert S.min_gap(e, CAR, o, CAR[None], v) == math.inf
    assert not S.collision(e, CAR, o, CAR[None], v)[0]


def test_stopped_leader_collides_and_scores_zero():
    ego = line(0.0, 15.0)
    other = np.tile([40.0, 0.0], (1, F, 1))
    out = S.plan_safety(ego, CAR, other, CAR[None], np.ones((1, F), bool),
                        ego_xy0=np.zeros(2), others_xy0=np.array([[40.0, 0.0]]))
    # gap 35 m closes at 15 m/s: contact at 2.33 s, first overlap at 2.4 s (step 12)
    assert out.collided and out.collision_step == 12
    assert out.collision_time_s == pytest.approx(2.4)
    assert out.at_fault_collision and out.at_fault_collision_time_s == pytest.approx(2.4)
    assert out.min_ttc_s == 0.0
    assert plan_score(out, progress_ref_m=out.progress_m) == 0.0


def test_at_fault_rear_end_lane_change_and_cut_in():
    t = DT * np.arange(F + 1)
    v = np.ones((1, F + 1), bool)
    # a follower 20 m behind at 25 m/s runs into the ego (15 m/s): |dx| < 5 when 20 - 10 t < 5,
    # first overlap at t = 1.6 s (step 8); not the ego's fault
    e, o = scene(0.0, 15.0, -20.0, 25.0)
    assert S.collision(e, CAR, o, CAR[None], v) == (True, 8, 0)
    assert not S.at_fault_profile(e, CAR, o, CAR[None], v).any()
    # the ego running into a slower leader (the mirror image): its fault, at the same step
    e, o = scene(0.0, 25.0, 20.0, 15.0)
    af = S.at_fault_profile(e, CAR, o, CAR[None], v)
    assert af[0, 8] and af.sum() == 1  # counted once, where the overlap starts
    # the ego moving left at 1 m/s into a car alongside in the left lane (dy 3.5 m): |dy| < 2
    # when 3.5 - t < 2, first overlap at t = 1.6 s: its fault; the car moving right into the
    # ego instead: not its fault
    ego_lc = line(0.0, 20.0, 0.0, 1.0, t=t)
    beside = line(1.0, 20.0, 3.5, t=t)[None]
    af = S.at_fault_profile(ego_lc, CAR, beside, CAR[None], v, ego_heading=np.zeros(F + 1),
                            others_heading=np.zeros((1, F + 1)))
    assert af[0, 8] and af.sum() == 1
    cut = line(1.0, 20.0, 3.5, -1.0, t=t)[None]
    ego_keep = line(0.0, 20.0, t=t)
    af = S.at_fault_profile(ego_keep, CAR, cut, CAR[None], v, ego_heading=np.zeros(F + 1),
                            others_heading=np.zeros((1, F + 1)))
    assert S.collision(ego_keep, CAR, cut, CAR[None], v, np.zeros(F + 1), np.zeros((1, F + 1)))[:2] == (True, 8)
    assert not af.any()


def test_at_fault_fast_rear_end_is_judged_end_to_end():
    """Closing at 30 m/s, the boxes go from 1 m apart to 5 m of length overlap in one 0.2 s
    step, more than their 2 m of width overlap: the contact is still end to end (the length
    axis is the one that came to overlap last), so being hit from behind is not the ego's fault
    and hitting a car ahead is."""
    v = np.ones((1, F + 1), bool)
    # follower 26 m behind at 40 m/s, ego at 10 m/s: |dx| = 26 - 30 t, < 5 first at t = 0.8 s
    # (dx = -2 m: 3 m of length overlap against 2 m of width)
    e, o = scene(0.0, 10.0, -26.0, 40.0)
    hit = S.overlap_profile(e, CAR, o, CAR[None], v)
    assert np.flatnonzero(hit[0])[0] == 4
    assert not S.at_fault_profile(e, CAR, o, CAR[None], v).any()
    e, o = scene(0.0, 40.0, 26.0, 10.0)  # the mirror image: the ego runs into it
    af = S.at_fault_profile(e, CAR, o, CAR[None], v)
    assert af[0, 4] and af.sum() == 1
    # a stopped ego is never at fault
    e, o = scene(0.0, 0.0, -20.0, 10.0)
    assert S.collision(e, CAR, o, CAR[None], v)[0] and not S.at_fault_profile(e, CAR, o, CAR[None], v).any()


def test_run_into_from_behind_does_not_zero_the_plan():
    follower = line(-20.0, 25.0)[None]
    out = S.plan_safety(line(0.0, 15.0), CAR, follower, CAR[None], np.ones((1, F), bool),
                        ego_xy0=np.zeros(2), others_xy0=np.array([[-20.0, 0.0]]))
    assert out.collided and out.collision_time_s == pytest.approx(1.6)
    assert not out.at_fault_collision and math.isnan(out.at_fault_collision_time_s)
    assert plan_score(out, progress_ref_m=out.progress_m) > 0.0


def test_invalid_points_are_ignored():
    ego = line(0.0, 15.0)
    other = np.tile([40.0, 0.0], (1, F, 1))
    valid = np.ones((1, F), bool)
    valid[0, 10:] = False
    other[0, 10:] = np.nan
    out = S.plan_safety(ego, CAR, other, CAR[None], valid,
                        ego_xy0=np.zeros(2), others_xy0=np.array([[40.0, 0.0]]))
    assert not out.collided and out.collision_step == -1
    assert math.isnan(out.collision_time_s)


# ------------------------------------------------------------------ cut-in


def test_cut_in_from_the_left():
    """Ego 20 m/s on y = 0; an agent 10.5 m ahead at 15 m/s, 3.5 m to the left, moving right at
    2 m/s (heading held at 0). Corridor (|dy| < 2) from t > 0.75 s, contact (dx < 5) from t > 1.1 s."""
    t = DT * np.arange(F + 1)
    e = line(0.0, 20.0, t=t)
    o = np.stack([10.5 + 15.0 * t, np.maximum(3.5 - 2.0 * t, 0.0)], -1)[None]
    v = np.ones((1, F + 1), bool)
    oh = np.zeros((1, F + 1))
    gap = S.gap_profile(e, CAR, o, CAR[None], v)
    assert np.isinf(gap[0, :4]).all()  # t <= 0.6 s: still in its lane
    assert gap[0, 4] == pytest.approx(1.5, abs=1e-6)  # t = 0.8: 10.5 - 5 * 0.8 - 5
    ttc = S.ttc_profile(e, CAR, o, CAR[None], v, others_heading=oh)
    assert ttc[0, 0] == pytest.approx(1.1, abs=1e-6)  # max(x: 5.5 / 5, y: 1.5 / 2)
    assert ttc[0, 1] == pytest.approx(0.9, abs=1e-6)  # below 0.95 s from t = 0.2 s
    hit = S.overlap_profile(e, CAR, o, CAR[None], v, others_heading=oh)
    assert not hit[0, :6].any() and hit[0, 6]  # first overlap at t = 1.2 s
    assert S.collision(e, CAR, o, CAR[None], v, others_heading=oh) == (True, 6, 0)

    # the same agent keeping its lane: nothing
    o_keep = np.stack([10.5 + 15.0 * t, np.full_like(t, 3.5)], -1)[None]
    assert not S.collision(e, CAR, o_keep, CAR[None], v)[0]
    assert S.min_ttc(e, CAR, o_keep, CAR[None], v) == math.inf
    assert S.min_gap(e, CAR, o_keep, CAR[None], v) == math.inf


def test_ttc_violation_bound():
    assert S.ttc_violation(0.9) and not S.ttc_violation(0.95) and not S.ttc_violation(math.inf)


# ------------------------------------------------------------------ followers


def follower_x(t):
    """20 m/s until 1 s, -4 m/s^2 until 2 s (16 m/s), then 16 m/s."""
    t1 = np.clip(t - 1.0, 0.0, 1.0)
    return 20.0 * np.minimum(t, 1.0) + 20.0 * t1 - 2.0 * t1**2 + 16.0 * np.maximum(t - 2.0, 0.0)


def test_follower_deceleration():
    t = DT * np.arange(F + 1)
    e = line(30.0, 20.0, t=t)
    o = np.stack([follower_x(t), np.zeros_like(t)], -1)[None]
    v = np.ones((1, F + 1), bool)
    assert S.max_follower_decel(e, CAR, o, CAR[None], v) == pytest.approx(4.0, abs=1e-6)
    # the same braking by an agent ahead of the ego is not a follower's
    ahead = o + np.array([60.0, 0.0])
    assert S.max_follower_decel(e, CAR, ahead, CAR[None], v) == 0.0
    # nor by one in the next lane
    side = o + np.array([0.0, 3.5])
    assert S.max_follower_decel(e, CAR, side, CAR[None], v) == 0.0


# ------------------------------------------------------------------ comfort


def test_comfort_braking_bounds():
    t = DT * np.arange(F + 1)
    hard = S.comfort(np.stack([30.0 * t - 2.5 * t * t, 0 * t], -1))
    assert hard["lon_acc_min"] == pytest.approx(-5.0, abs=1e-6) and not hard["comfortable"]
    soft = S.comfort(np.stack([20.0 * t - 1.0 * t * t, 0 * t], -1))
    assert soft["lon_acc_min"] == pytest.approx(-2.0, abs=1e-6)
    assert soft["jerk_max"] == pytest.approx(0.0, abs=1e-6) and soft["comfortable"]


def test_comfort_jerk_exact():
    t = DT * np.arange(F + 1)
    c = S.comfort(np.stack([20.0 * t + 0.3 * t**3 / 6.0, 0 * t], -1))  # constant jerk 0.3
    assert c["lon_jerk_max"] == pytest.approx(0.3, abs=1e-6)
    assert c["jerk_max"] == pytest.approx(0.3, abs=1e-6)
    assert c["lon_acc_max"] == pytest.approx(0.3 * 4.8, abs=1e-6)  # last interior step
    # -2 m/s^2 for 2 s, then hold: accelerations ..., -2, -2, -1, 0, 0, ... -> windowed slope
    # at the kink (i = -2..2): (4 + 2) / 10 / 0.2 = 3 m/s^3 (unfiltered it would be 5)
    x = 20.0 * t - np.minimum(t, 2.0) ** 2 - 4.0 * np.maximum(t - 2.0, 0.0)
    c = S.comfort(np.stack([x, 0 * t], -1))
    assert c["lon_jerk_max"] == pytest.approx(3.0, abs=1e-6) and c["comfortable"]


def test_comfort_yaw_rate_on_a_circle():
    t = DT * np.arange(F + 1)
    w = 20.0 / 100.0  # 20 m/s on a 100 m radius
    xy = 100.0 * np.stack([np.sin(w * t), 1.0 - np.cos(w * t)], -1)
    c = S.comfort(xy)
    assert c["yaw_rate_max"] == pytest.approx(0.2, abs=1e-9)  # central chords are tangent
    assert c["lat_acc_max"] == pytest.approx(4.0, rel=1e-2)  # v^2 / r
    assert c["comfortable"]
    w = 20.0 / 15.0
    assert not S.comfort(15.0 * np.stack([np.sin(w * t), 1.0 - np.cos(w * t)], -1))["comfortable"]


# ------------------------------------------------------------------ scoring


def safe(progress=100.0, **kw):
    d = {"collided": False, "collision_step": -1, "collision_time_s": math.nan, "collision_with": -1,
         "at_fault_collision": False, "at_fault_collision_time_s": math.nan, "min_ttc_s": math.inf,
         "ttc_violation": False, "min_gap_m": 20.0, "small_gap": False, "max_follower_decel_mps2": 0.0,
         "progress_m": progress, "comfortable": True, "comfort": {}}
    d.update(kw)
    return S.PlanSafety(**d)


def test_scoring():
    assert plan_score(safe(), 100.0) == pytest.approx(1.0)
    assert plan_score(safe(collided=True, at_fault_collision=True), 100.0) == 0.0
    assert plan_score(safe(collided=True), 100.0) == pytest.approx(1.0)  # run into from behind
    assert plan_score(safe(), 100.0) == plan_score(safe(), 100.0)
    assert plan_score(safe(progress=100.0), 100.0) > plan_score(safe(progress=80.0), 100.0)
    assert plan_score(safe(progress=80.0), 100.0) == pytest.approx((5 * 0.8 + 9) / 14)
    assert plan_score(safe(ttc_violation=True), 100.0) == pytest.approx(0.5 * 9 / 14)
    assert plan_score(safe(min_gap_m=1.0), 100.0) == pytest.approx(0.5)
    assert plan_score(safe(comfortable=False), 100.0) == pytest.approx(12 / 14)
    assert sub_scores(safe(max_follower_decel_mps2=4.0), 100.0)["follower"] == pytest.approx(0.5)
    assert sub_scores(safe(max_follower_decel_mps2=2.0), 100.0)["follower"] == 1.0
    assert sub_scores(safe(max_follower_decel_mps2=7.0), 100.0)["follower"] == 0.0
    assert sub_scores(safe(progress=0.0), 0.0)["progress"] == 1.0  # nobody moves


def test_scoring_soft_ttc_margin():
    # off (the default): any TTC that holds the 0.95 s bound counts in full
    assert plan_score(safe(min_ttc_s=1.0), 100.0) == pytest.approx(1.0)
    # the ramp from 0.95 s (0) to 2.95 s (1): 1.45 s is a quarter of the way, C_ttc = 0.25
    assert sub_scores(safe(min_ttc_s=1.45), 100.0, ttc_soft_s=2.95)["ttc"] == pytest.approx(0.25)
    assert plan_score(safe(min_ttc_s=1.45), 100.0, ttc_soft_s=2.95) == pytest.approx((9 + 5 * 0.25) / 14)
    assert plan_score(safe(min_ttc_s=float("inf")), 100.0, ttc_soft_s=2.95) == pytest.approx(1.0)
    assert plan_score(safe(min_ttc_s=4.0), 100.0, ttc_soft_s=2.95) == pytest.approx(1.0)
    # a violation is scored as before, margin or not
    v = safe(min_ttc_s=0.5, ttc_violation=True)
    assert plan_score(v, 100.0, ttc_soft_s=2.95) == plan_score(v, 100.0) == pytest.approx(0.5 * 9 / 14)
    with pytest.raises(ValueError):
        sub_scores(safe(min_ttc_s=2.0), 100.0, ttc_soft_s=0.9)


def test_best_plan_tie_break():
    assert best_plan({"keep": 0.7, "left": 0.9, "right": 0.9}) == "left"
    assert best_plan({"right": 0.9, "left": 0.9}) == "right"
    assert best_plan({"a": float("nan"), "b": 0.1}) == "b"
    with pytest.raises(ValueError):
        best_plan({})


def test_plan_safety_end_to_end_scores_rank():
    """Two plans behind a 10 m/s leader 50 m ahead: keeping 20 m/s collides, braking doesn't."""
    other = line(50.0, 10.0)[None]
    valid = np.ones((1, F), bool)
    kw = dict(ego_xy0=np.zeros(2), others_xy0=np.array([[50.0, 0.0]]),
              ego_v0=np.array([20.0, 0.0]), others_v0=np.array([[10.0, 0.0]]))
    keep = S.plan_safety(line(0.0, 20.0), CAR, other, CAR[None], valid, **kw)
    brake_x = 20.0 * T_FUT - 1.0 * T_FUT**2  # -2 m/s^2: 20 -> 10 m/s over 5 s
    brake = S.plan_safety(np.stack([brake_x, 0 * T_FUT], -1), CAR, other, CAR[None], valid, **kw)
    assert keep.collided and not brake.collided
    assert keep.min_ttc_s == 0.0
    assert brake.min_gap_m == pytest.approx(45.0 - 25.0, abs=1e-6)  # gap 45 - (10 t - t^2) at 5 s
    assert brake.comfortable and not brake.ttc_violation
    ref = max(keep.progress_m, brake.progress_m)
    scores = {"keep": plan_score(keep, ref), "brake": plan_score(brake, ref)}
    assert best_plan(scores) == "brake" and scores["keep"] == 0.0


def test_plan_safety_batch_against_the_profile_functions():
    """Three plans, each with its own futures of 4 agents (one absent now, one leaving): every
    plan's dict from the batch equals what the public per-check functions give on that plan's
    timeline (current state prepended), and `plan_safety` (one plan) gives the same dicts."""
    from epgsim.evaluate.safety import plan_safety, plan_safety_batch

    rng = np.random.default_rng(3)
    t = 0.2 * np.arange(1, 26)
    plans = np.stack([np.stack([v * t, lat * np.clip(t / 3, 0, 1)], -1) for v, lat in ((20, 0), (14, 0), (18, 3.7))])
    xy0 = np.array([[12.0, 0.0], [-30.0, 0.2], [np.nan, np.nan], [5.0, 3.7]])
    speeds = np.array([13.0, 16.0, 20.0, 19.0])
    base = np.nan_to_num(xy0)[:, None, :] + np.stack([speeds[:, None] * t, np.zeros((4, 25))], -1)  # (4, 25, 2)
    base[2, :, 1] = -3.7  # absent now, then in the lane to the right
    others = np.stack([base + rng.normal(0.0, 0.1 * (k + 1), base.shape) for k in range(3)])
    valid = np.ones((4, 25), bool)
    valid[3, 15:] = False
    size = np.array([[4.8, 1.9], [12.0, 2.5], [4.5, 1.8], [2.2, 0.8]])
    ego = np.array([4.8, 1.9])
    batch = plan_safety_batch(plans, ego, others, size, valid, ego_xy0=np.zeros(2), others_xy0=xy0)
    assert len(batch) == 3
    for k in range(3):
        e = np.concatenate([np.zeros((1, 2)), plans[k]])
        v = np.concatenate([np.isfinite(xy0).all(-1)[:, None], valid], 1)
        o = np.where(v[..., None], np.concatenate([xy0[:, None], others[k]], 1), 0.0)
        collided, step, with_i = S.collision(e, ego, o, size, v)
        fault = np.flatnonzero(S.at_fault_profile(e, ego, o, size, v).any(0))
        expected = {
            "collided": collided, "collision_step": step, "collision_with": with_i,
            "at_fault_collision": bool(fault.size), "min_ttc_s": S.min_ttc(e, ego, o, size, v),
            "min_gap_m": S.min_gap(e, ego, o, size, v), "max_follower_decel_mps2": S.max_follower_decel(e, ego, o, size, v),
            "progress_m": S.progress(plans[k], np.zeros(2)), "comfortable": S.comfort(e)["comfortable"],
        }
        for key, value in expected.items():
            assert getattr(batch[k], key) == value, (k, key)
        one = plan_safety(plans[k], ego, others[k], size, valid, ego_xy0=np.zeros(2), others_xy0=xy0)
        assert {key: str(x) for key, x in one.to_dict().items()} == {key: str(x) for key, x in batch[k].to_dict().items()}
    assert [b.collided for b in batch] == [True, False, True]
    # the plans' comfort, computed once and handed in, is the one the batch computes itself
    comforts = S.plan_comfort(plans, np.zeros(2))
    assert [c for c in comforts] == [b.comfort for b in batch]
    given = plan_safety_batch(plans, ego, others, size, valid, ego_xy0=np.zeros(2), others_xy0=xy0, ego_comfort=comforts)
    assert [str(g) for g in given] == [str(b) for b in batch]
    assert S.plan_comfort(plans[:1])[0] == S.comfort(plans[0])  # no current position: the plan alone


def test_sat_extents_and_projections_at_30_degrees():
    """`_sat` against its definition, R_k = sum over both boxes of sum_j half_j |a_k . b_j|
    (a_k the 4 axes, b_j a box's own length and width directions), at angles where |cos| and
    |sin| differ."""
    def axes(yaw):
        return np.array([[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])

    for ya, yb in ((0.0, np.radians(30.0)), (np.radians(10.0), np.radians(-65.0)), (np.radians(100.0), 0.3)):
        sa, sb, d = np.array([4.8, 1.9]), np.array([12.0, 2.5]), np.array([3.0, -1.5])
        R, (p,) = S._sat(d, ya, sa, yb, sb)
        ax = np.concatenate([axes(ya), axes(yb)])
        want = [sum(h * abs(ax[k] @ bj) for box, size in ((axes(ya), sa), (axes(yb), sb))
                    for bj, h in zip(box, size / 2.0)) for k in range(4)]
        np.testing.assert_allclose(R, want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(p, ax @ d, rtol=0, atol=1e-12)


def test_head_on_gap_closing():
    """An oncoming car: 50 m apart centre to centre, each at 10 m/s towards the other. The gap
    (45 m bumper to bumper) closes at 20 m/s: TTC 2.25 s, contact at 2.25 s, the first
    overlapping step at 2.4 s (timeline step 12); its heading is taken from its motion (pi)."""
    e, o = scene(0.0, 10.0, 50.0, -10.0)
    v = np.ones((1, F + 1), bool)
    gap = S.gap_profile(e, CAR, o, CAR[None], v)
    ttc = S.ttc_profile(e, CAR, o, CAR[None], v)
    assert gap[0, 0] == pytest.approx(45.0, abs=1e-6)
    assert gap[0, 5] == pytest.approx(25.0, abs=1e-6)  # 1 s later
    assert ttc[0, 0] == pytest.approx(2.25, abs=1e-6) and ttc[0, 5] == pytest.approx(1.25, abs=1e-6)
    assert S.collision(e, CAR, o, CAR[None], v) == (True, 12, 0)
    out = S.plan_safety(e[1:], CAR, o[:, 1:], CAR[None], v[:, 1:], ego_xy0=e[0], others_xy0=o[:, 0])
    assert out.collided and out.collision_time_s == pytest.approx(2.4) and out.ttc_violation
    # the same two cars 3.7 m apart across the road pass each other: no gap, no TTC, no contact
    e, o = scene(0.0, 10.0, 50.0, -10.0, other_y0=3.7)
    assert S.min_ttc(e, CAR, o, CAR[None], v) == math.inf and not S.collision(e, CAR, o, CAR[None], v)[0]
