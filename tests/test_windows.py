import math

import numpy as np
import pytest

from epgsim.data.tracks import Tracks
from epgsim.data.windows import (
    N_FUTURE,
    N_HISTORY,
    cut_windows,
    neighbours,
    stack_windows,
    to_local,
    to_world,
)

LANE_W = 3.6


def _tracks(ids, xy, lane, valid, heading=None, dt=0.2):
    xy = np.asarray(xy, float)
    T, V = xy.shape[:2]
    valid = np.asarray(valid, bool)
    xy = np.where(valid[..., None], xy, 0.0)
    return Tracks(
        t=np.arange(T) * dt, ids=np.asarray(ids, np.int64), category=np.arange(V, dtype=np.int8) % 3,
        size=np.tile([4.5, 1.8], (V, 1)), xy=xy, velocity=np.zeros((T, V, 2)),
        heading=np.zeros((T, V)) if heading is None else np.asarray(heading, float),
        lane=np.where(valid, np.asarray(lane, np.int16), -1).astype(np.int16), valid=valid, dt_s=dt,
    )


def _y(lane, n_lanes=4):
    return (n_lanes - lane - 0.5) * LANE_W


def test_neighbourhood_rule():
    # (id, x, lane, valid): the ego is id 1 at x = 100 in lane 1 of 4
    cars = [
        (1, 100.0, 1, True),    # ego: excluded
        (2, 120.0, 1, True),    # 20 m ahead, same lane: in
        (3, 130.0, 1, True),    # 30 m ahead: too far
        (4, 72.57, 0, True),    # exactly 27.43 m behind, left lane: in (boundary included)
        (5, 101.0, 3, True),    # two lanes right: out
        (6, 95.0, 2, True),     # 5 m behind, right lane: in
        (7, 110.0, 1, False),   # not valid at this frame: out
        (8, 127.43, 2, True),   # exactly 27.43 m ahead, right lane: in
        (9, 127.44, 1, True),   # 1 cm beyond the boundary: out
        (10, 99.0, -1, True),   # off the lanes: out
    ]
    ids = [c[0] for c in cars]
    xy = [[[c[1], _y(c[2]) if c[2] >= 0 else -5.0] for c in cars]]
    tr = _tracks(ids, xy, [[c[2] for c in cars]], [[c[3] for c in cars]])
    got = tr.ids[neighbours(tr, 0, 0)].tolist()
    # sorted by distance: 6 (6.16 m), 2 (20 m), then 4 and 8 tie at 27.66 m -> by id
    assert got == [6, 2, 4, 8]
    assert tr.ids[neighbours(tr, 0, 0, adjacent_lanes=2)].tolist() == [6, 5, 2, 4, 8]  # 5 at 7.27 m
    assert tr.ids[neighbours(tr, 0, 0, longitudinal_m=20.0)].tolist() == [6, 2]
    assert tr.ids[neighbours(tr, 0, 0, adjacent_lanes=0)].tolist() == [2]
    # the motorcyclist off the lanes has no neighbours
    assert neighbours(tr, 0, ids.index(10)).size == 0


def test_local_world_transform():
    origin = np.array([10.0, 5.0])
    # heading pi/2: local x is world +y, local y is world -x
    np.testing.assert_allclose(to_local([10.0, 7.0], origin, math.pi / 2), [2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(to_local([11.0, 5.0], origin, math.pi / 2), [0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(to_local([[13.0, 9.0]], origin, 0.0), [[3.0, 4.0]])
    # 30 degrees: world offset (1, 0) -> local (cos 30, -sin 30)
    np.testing.assert_allclose(to_local([11.0, 5.0], origin, math.pi / 6), [math.sqrt(3) / 2, -0.5])
    np.testing.assert_allclose(to_world([2.0, 0.0], origin, math.pi / 2), [10.0, 7.0], atol=1e-12)
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(3, 7, 2)) * 50
    for heading in (0.0, 0.3, -2.5):
        back = to_world(to_local(pts, origin, heading), origin, heading)
        np.testing.assert_allclose(back, pts, atol=1e-12)


def _scene41():
    """41 frames at 5 Hz: exactly one window (current frame 15) per full vehicle."""
    T = 41
    t = np.arange(T) * 0.2
    ids = [1, 2, 3, 4, 5]
    xy = np.zeros((T, 5, 2))
    xy[:, 0] = np.stack([50 + 20 * t, np.full(T, _y(1))], 1)   # ego, lane 1, 20 m/s
    xy[:, 1] = np.stack([40 + 20 * t, np.full(T, _y(0))], 1)   # appears at frame 5
    xy[:, 2] = np.stack([60 + 22 * t, np.full(T, _y(2))], 1)   # leaves after frame 30
    xy[:, 3] = np.stack([300 + 20 * t, np.full(T, _y(3))], 1)  # full but far away
    xy[:, 4] = np.stack([55 + 20 * t, np.full(T, _y(1))], 1)   # gone before the current frame
    lane = np.tile([1, 0, 2, 3, 1], (T, 1))
    valid = np.ones((T, 5), bool)
    valid[:5, 1] = False
    valid[31:, 2] = False
    valid[11:, 4] = False
    return _tracks(ids, xy, lane, valid)


def test_window_masks_and_values():
    tr = _scene41()
    (w,) = cut_windows(tr, ego_ids=[1], scene_id="s0", source="test")
    assert w.ids.tolist() == [1, 2, 3]  # ego first, then id 2 (10.6 m away), id 3 (16.4 m)
    assert w.kind == "natural" and w.frame == 15 and w.t_s == pytest.approx(3.0)
    assert (w.scene_id, w.source) == ("s0", "test")
    assert w.history.shape == (3, N_HISTORY, 2) and w.future.shape == (3, N_FUTURE, 2)
    np.testing.assert_allclose(w.origin, [110.0, _y(1)])
    assert w.heading_rad == 0.0
    # ego: current point at the origin, plan = its future, 4 m per step along x
    np.testing.assert_allclose(w.history[0, -1], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(w.ego_plan, np.stack([4.0 * np.arange(1, 26), np.zeros(25)], 1), atol=1e-9)
    np.testing.assert_array_equal(w.future[0], w.ego_plan)
    assert w.history_valid[0].all() and w.future_valid[0].all()
    # id 2 appears at frame 5 = history index 5
    a = 1
    assert w.history_valid[a].tolist() == [False] * 5 + [True] * 11
    assert (w.history[a, :5] == 0).all()
    np.testing.assert_allclose(w.history[a, 5], [40 + 20 * 1.0 - 110.0, LANE_W], atol=1e-9)
    assert w.future_valid[a].all()
    # id 3 valid up to frame 30 = future index 14, then gone
    b = 2
    assert w.history_valid[b].all()
    assert w.future_valid[b].tolist() == [True] * 15 + [False] * 10
    assert (w.future[b, 15:] == 0).all()
    np.testing.assert_allclose(w.future[b, 14], [60 + 22 * 6.0 - 110.0, -LANE_W], atol=1e-9)
    assert w.lane.tolist() == [1, 0, 2]
    # dropping targets that leave during the future
    (w2,) = cut_windows(tr, ego_ids=[1], require_full_future_for_targets=True)
    assert w2.ids.tolist() == [1, 2]
    # any full vehicle can be the ego: ids 1 and 4 (alone, far ahead)
    ws = cut_windows(tr, kind="planned")
    assert [x.ids.tolist() for x in ws] == [[1, 2, 3], [4]]
    assert {x.kind for x in ws} == {"planned"}
    with pytest.raises(ValueError):
        cut_windows(tr, kind="imagined")


def test_window_in_ego_heading_frame():
    tr = _scene41()
    heading = np.full(tr.heading.shape, math.pi / 2)
    tr = Tracks(**{**tr.__dict__, "heading": heading})
    (w,) = cut_windows(tr, ego_ids=[1], frame_heading="ego")
    assert w.heading_rad == pytest.approx(math.pi / 2)
    # the ego moves along world +x = local -y
    np.testing.assert_allclose(w.ego_plan[0], [0.0, -4.0], atol=1e-9)
    np.testing.assert_allclose(to_world(w.future[0], w.origin, w.heading_rad), tr.xy[16:41, 0], atol=1e-9)


def _single(T, gap=None):
    xy = np.stack([np.arange(T) * 4.0, np.full(T, _y(1))], 1)[:, None]
    valid = np.ones((T, 1), bool)
    if gap is not None:
        valid[gap] = False
    return _tracks([7], xy, np.ones((T, 1)), valid)


def test_number_of_windows():
    assert len(cut_windows(_single(40))) == 0
    assert len(cut_windows(_single(41))) == 1
    ws = cut_windows(_single(60))
    assert len(ws) == 20 and [w.frame for w in ws] == list(range(15, 35))
    assert [w.frame for w in cut_windows(_single(60), stride=3)] == [15, 18, 21, 24, 27, 30, 33]
    # missing at frame 50: only current frames 15..24 keep it valid for 41 frames
    assert [w.frame for w in cut_windows(_single(60, gap=50))] == list(range(15, 25))
    assert cut_windows(_single(60), ego_ids=[99]) == []
    with pytest.raises(ValueError, match="dt_s"):
        cut_windows(Tracks(**{**_single(60).__dict__, "dt_s": 0.1}))


def test_stack_windows():
    tr = _scene41()
    ws = cut_windows(tr)  # 3 agents and 1 agent
    batch = stack_windows(ws)
    assert batch["history"].shape == (2, 3, 16, 2) and batch["future"].shape == (2, 3, 25, 2)
    assert batch["history_valid"].shape == (2, 3, 16) and batch["future_valid"].shape == (2, 3, 25)
    assert batch["agent_mask"].tolist() == [[True, True, True], [True, False, False]]
    assert batch["ids"].tolist() == [[1, 2, 3], [4, -1, -1]]
    assert batch["ego_plan"].shape == (2, 25, 2) and batch["origin"].shape == (2, 2)
    assert batch["heading"].tolist() == [0.0, 0.0]
    assert batch["category"].shape == (2, 3)
    assert not batch["history_valid"][1, 1:].any() and (batch["future"][1, 1:] == 0).all()
    np.testing.assert_allclose(batch["history"][0, 2], ws[0].history[2], atol=1e-5)
    assert stack_windows(ws, n_max=5)["agent_mask"].shape == (2, 5)
    with pytest.raises(ValueError):
        stack_windows(ws, n_max=2)
