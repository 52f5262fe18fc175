"""The run's figures on hand-built records: the bird's-eye what-if, its animation, the safety
timeline, the choice of a decision, and the record of the vehicles beyond the window."""

from __future__ import annotations

import os

import numpy as np
import pytest

from epgsim.closedloop import birdseye as B
from epgsim.closedloop import figures as F
from epgsim.closedloop.step import Decision, PlanFlags
from epgsim.closedloop.surroundings import Surroundings, surroundings_of
from epgsim.core import N_FUTURE, N_HISTORY, STEP_S, Scene
from epgsim.data.tracks import Tracks
from epgsim.data.windows import Window
from epgsim.evaluate.safety import PlanSafety

T = STEP_S * np.arange(1, N_FUTURE + 1)
ROAD = B.RoadView(lanes=3, lane_width_m=3.7, length_m=2000.0, ramp=(400.0, 200.0, 200.0, "angled"),
                  bottleneck=(700.0, 100.0, 5.0))


def _row(collided=False, ttc=float("inf"), gap=20.0, with_i=-1, step=-1) -> PlanSafety:
    return PlanSafety(collided=collided, collision_step=step, collision_time_s=step * STEP_S if collided else np.nan,
                      collision_with=with_i, at_fault_collision=collided, at_fault_collision_time_s=np.nan,
                      min_ttc_s=ttc, ttc_violation=ttc < 0.95, min_gap_m=gap, small_gap=False,
                      max_follower_decel_mps2=0.0, progress_m=50.0, comfortable=True, comfort={})


def _decision(t_s=10.0, chosen=None, collide=True) -> Decision:
    """The ego at world (500, 5.55) (lane 1 of 3) at 10 m/s; window agent 5 10 m behind in its
    lane; vehicle 9, 45 m ahead in lane 0, outside the window (the true check's index 1). Plan
    0 keeps the lane; plan 1 changes left and its true branch collides with vehicle 9 at step 10."""
    origin = np.array([500.0, 5.55])
    hist = np.stack([np.stack([10.0 * (np.arange(N_HISTORY) - 15) * STEP_S, np.zeros(N_HISTORY)], 1),
                     np.stack([-10.0 + 10.0 * (np.arange(N_HISTORY) - 15) * STEP_S, np.zeros(N_HISTORY)], 1)])
    w = Window(history=hist, history_valid=np.ones((2, N_HISTORY), bool), future=np.zeros((2, N_FUTURE, 2)),
               future_valid=np.zeros((2, N_FUTURE), bool), category=np.array([0, 1], np.int8), ids=np.array([0, 5]),
               size=np.array([[4.8, 1.9], [12.0, 2.5]]), lane=np.array([1, 1], np.int16),
               ego_plan=np.zeros((N_FUTURE, 2)), origin=origin, heading_rad=0.0, t_s=t_s, kind="planned")
    keep = np.stack([10.0 * T, np.zeros(N_FUTURE)], 1)
    left = np.stack([10.0 * T, 3.7 * np.clip(T / 3.0, 0, 1)], 1)
    plans = np.stack([keep, left])
    true = np.zeros((2, 2, N_FUTURE, 2))
    true[:, 0] = plans
    true[:, 1] = np.stack([-10.0 + 10.0 * T, np.zeros(N_FUTURE)], 1)
    pred = true.copy()
    pred[:, 1, :, 0] -= 0.5 * T
    sur = Surroundings(ids=np.array([9]), category=np.array([2], np.int8), size=np.array([[2.2, 0.8]]),
                       xy0=np.array([[45.0, 3.7]]), heading_rad=np.zeros(1),
                       true=np.broadcast_to(np.stack([45.0 + 5.0 * T, np.full(N_FUTURE, 3.7)], 1),
                                            (2, 1, N_FUTURE, 2)).copy(),
                       true_valid=np.ones((2, 1, N_FUTURE), bool),
                       predicted=np.stack([45.0 + 6.0 * T, np.full(N_FUTURE, 3.7)], 1)[None],
                       window_heading_rad=np.zeros(2), checked_ids=np.array([5, 9]))
    rows = [_row(), _row(collided=collide, ttc=0.4, gap=1.0, with_i=1 if collide else -1, step=10 if collide else -1)]
    safety = {"true": rows, "epg_mgcn": [_row(), _row(ttc=2.0)], "cv": [_row(), _row(ttc=1.5)]}
    return Decision(t_s, ("epg_mgcn", "oracle"), w, ("keep", "change_left"), plans,
                    [PlanFlags(False, False)] * 2, true, np.ones((2, 2, N_FUTURE), bool),
                    {"epg_mgcn": pred, "cv": true.copy()}, safety,
                    {"true": np.array([0.9, 0.0]), "epg_mgcn": np.array([0.8, 0.95]), "cv": np.array([0.8, 0.7])},
                    np.zeros(2, bool), 0.0, {"keep": (), "change_left": ()},
                    chosen=chosen if chosen is not None else {"epg_mgcn": "change_left", "oracle": "keep"},
                    surroundings=sur)


def _gids(ax) -> set[str]:
    return {p.get_gid() for p in ax.patches if p.get_gid()}


def test_every_vehicle_the_checks_judged_is_drawn_in_every_panel_with_shared_limits():
    from epgsim.plots import plt

    d = _decision()
    fig = F.what_if_drawing(d, ROAD)
    try:
        axes = fig.axes
        assert len(axes) == 2
        for ax in axes:  # the ego, the window's agent and the vehicle beyond the window
            assert _gids(ax) == {"vehicle-0", "vehicle-5", "vehicle-9"}
        assert len({ax.get_xlim() for ax in axes}) == 1 and len({ax.get_ylim() for ax in axes}) == 1
        (x0, x1), (y0, y1) = axes[0].get_xlim(), axes[0].get_ylim()
        # vehicle 9 at t0 (45 m) and at 5 s on its true (70 m) and predicted (75 m) futures: in view
        assert x0 <= -10.0 - 6.0 and x1 >= 75.0 + 1.1
        # the road: lanes 0 ... 3 x 3.7 m, world y (the ego's lane 1 centre at 5.55)
        assert y0 <= 0.0 and y1 >= 3 * 3.7
        assert all(ax.get_aspect() == 1.0 for ax in axes)
        assert "world frame" in axes[0].get_ylabel() and "from the ego" in axes[-1].get_xlabel()
        # the box of vehicle 9 at t0: 45 m ahead of the ego, at world y 5.55 + 3.7
        box = next(p for p in axes[0].patches if p.get_gid() == "vehicle-9")
        assert box.get_xy()[:4, 0].mean() == pytest.approx(45.0) and box.get_xy()[:4, 1].mean() == pytest.approx(9.25)
        # the collision partner of plan 1 is outlined red, not in plan 0
        assert next(p for p in axes[1].patches if p.get_gid() == "vehicle-9").get_edgecolor()[:3] == pytest.approx(
            (0.839, 0.153, 0.157), abs=1e-3)
        t0, t1 = axes[0].get_title(loc="left"), axes[1].get_title(loc="left")
        assert "true score 0.90" in t0 and "epg_mgcn 0.80" in t0 and "chosen by oracle" in t0
        assert "true: COLLISION at 2.0 s" in t1 and "epg_mgcn: min TTC 2.0 s" in t1 and "chosen by epg_mgcn" in t1
    finally:
        plt.close(fig)


def test_a_vehicle_beyond_the_window_is_drawn_without_surroundings_only_for_the_window():
    from dataclasses import replace

    from epgsim.plots import plt

    fig = F.what_if_drawing(replace(_decision(), surroundings=None), None)
    try:
        assert _gids(fig.axes[0]) == {"vehicle-0", "vehicle-5"}
    finally:
        plt.close(fig)


def test_what_if_file_is_written_atomically(tmp_path, monkeypatch):
    path = tmp_path / "what_if.png"
    path.write_bytes(b"old")

    def fail(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        F.what_if_figure(_decision(), path, road=ROAD, dpi=40)
    assert path.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["what_if.png"]
    monkeypatch.undo()
    F.what_if_figure(_decision(), path, road=ROAD, dpi=40)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and sorted(p.name for p in tmp_path.iterdir()) == ["what_if.png"]


def test_animation_has_the_stated_frames_and_size(tmp_path):
    from PIL import Image

    from epgsim.closedloop.animation import FRAMES, what_if_animation

    a = what_if_animation(_decision(), tmp_path / "a.gif", road=ROAD, width_in=5.0, dpi=40, mp4=False)
    assert (a.frames, a.width_px, a.mp4) == (26, 200, None) and FRAMES == 26
    with Image.open(a.gif) as im:
        assert im.n_frames == 26 and im.size == (a.width_px, a.height_px)
        assert im.info["duration"] == 200  # 5 frames per second: real time
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(25)
        last = np.asarray(im.convert("RGB"))
    assert (first != last).any()  # the vehicles moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif"]


def test_pick_decision_by_time_worst_and_typical():
    ds = [_decision(10.0, collide=False), _decision(11.0), _decision(12.0, collide=False)]
    assert F.pick_decision(ds, "worst").t_s == 11.0  # the chosen change_left collides there
    assert F.pick_decision(ds, "11.9").t_s == 12.0 and F.pick_decision(ds, "10.4").t_s == 10.0
    assert F.pick_decision(ds, "typical").t_s == 11.0  # every one has a follower in the ego's lane: the middle
    with pytest.raises(ValueError, match="typical"):
        F.pick_decision(ds, "soon")
    # decisions with an event of a chosen plan (a collision, a TTC below the bound) only
    quiet = _decision(13.0, chosen={"epg_mgcn": "keep", "oracle": "keep"})
    assert [d.t_s for d in F.event_decisions([*ds, quiet])] == [11.0, 10.0, 12.0]
    assert F.decision_label(ds[0]) == "t010.0_epg_mgcn-oracle"


def test_safety_timeline_and_error_figures_are_written(tmp_path):
    from types import SimpleNamespace

    ds = [_decision(10.0, collide=False), _decision(11.0)]
    run = SimpleNamespace(decisions=ds, chosen={"epg_mgcn": [], "oracle": []})
    F.safety_timeline_figure(run, tmp_path / "s.png", title="test")
    F.error_horizon_figure(ds, tmp_path / "e.png")
    assert all((tmp_path / n).read_bytes()[:4] == b"\x89PNG" for n in ("s.png", "e.png"))


def test_surroundings_hold_the_vehicles_beyond_the_window_with_their_branches():
    """Vehicles 0 (ego), 5 (in the window), 9 (40 m ahead, outside it); a branch of 25 steps
    in which 9 drives at 8 m/s; the predicted check's constant velocity is 10 m/s."""
    def scene(t, x9):
        return Scene(t=t, ids=np.array([0, 5, 9]), category=np.array([0, 0, 1], np.int8),
                     xy=np.array([[100.0 + 10 * t, 1.85], [90.0 + 10 * t, 1.85], [x9, 5.55]]),
                     velocity=np.array([[10.0, 0], [10.0, 0], [10.0, 0]]), heading=np.array([0.0, 0.0, 0.1]),
                     size=np.array([[4.8, 1.9], [4.8, 1.9], [12.0, 2.5]]), lane=np.array([1, 1, 0], np.int16))

    from epgsim.perception import perceived_traffic

    scene0 = scene(0.0, 140.0)
    future = [scene(t, 140.0 + 8.0 * t) for t in T]
    w = _decision().window
    w = Window(**{**{f: getattr(w, f) for f in w.__dataclass_fields__}, "origin": np.array([100.0, 1.85]),
                  "ids": np.array([0, 5])})
    s = surroundings_of(w, scene0, perceived_traffic(scene0, 60.0), perceived_traffic(scene0),
                        [Tracks.from_scenes(future, STEP_S)])
    assert s.ids.tolist() == [9] and s.checked_ids.tolist() == [5, 9] and s.category.tolist() == [1]
    assert s.xy0 == pytest.approx(np.array([[40.0, 3.7]])) and s.heading_rad.tolist() == [0.1]
    assert s.true[0, 0, -1] == pytest.approx([80.0, 3.7]) and s.true_valid.all()
    assert s.predicted[0, -1] == pytest.approx([90.0, 3.7])
    assert s.window_heading_rad.tolist() == [0.0, 0.0]


def test_realism_figure_names_its_reference_and_labels_every_axis(monkeypatch):
    import epgsim.plots as P
    from epgsim.realism import QUANTITIES, plot_distributions

    seen = []
    monkeypatch.setattr(P, "save_figure", lambda fig, path, dpi=110: seen.append(fig))
    rng = np.random.default_rng(0)
    samples = {q: rng.uniform(0, 5, 50) for q in QUANTITIES}
    plot_distributions(samples, samples, "unused.png", synthetic_label="tuned", reference_label="i80_dev")
    fig = seen[0]
    assert fig._suptitle.get_text() == "tuned against i80_dev: distributions of the windows' agents"
    assert all(ax.get_ylabel().startswith("density") for ax in fig.axes)
    assert "i80_dev (real, n = 50)" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    P.plt.close(fig)


def test_animation_as_mp4_where_ffmpeg_is_installed(tmp_path):
    import shutil
    import subprocess

    from matplotlib import animation as A

    from epgsim.closedloop.animation import what_if_animation

    if not A.writers.is_available("ffmpeg") or shutil.which("ffprobe") is None:
        pytest.skip("no ffmpeg/ffprobe: the animation is a GIF only")
    a = what_if_animation(_decision(), tmp_path / "a.gif", road=ROAD, width_in=5.0, dpi=40)
    assert a.mp4 == tmp_path / "a.mp4"
    out = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-show_entries",
                          "stream=nb_read_frames,width,height,r_frame_rate", "-of", "default=nw=1", str(a.mp4)],
                         capture_output=True, text=True, check=True).stdout.split()
    assert f"nb_read_frames={a.frames}" in out and "r_frame_rate=5/1" in out and "width=200" in out
