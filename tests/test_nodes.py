"""Live simulation nodes (`epgsim.branching.nodes`): branches by fork are exact, a main line that goes on
through branch continuations is one uninterrupted simulation (lane changes under way and all),
and a failing branch is reported with nothing left running."""

import numpy as np
import pytest
from backend_checks import max_diff

from epgsim.branching import nodes
from epgsim.scenario import parse_scenario
from epgsim.sim.base import KEEP, EgoCommand
from epgsim.sim.sumo import SumoBackend

pytestmark = pytest.mark.skipif(not nodes.supported(), reason="nodes need Linux")

SCENARIO = parse_scenario({
    "name": "tiny_nodes", "backend": "sumo", "duration_s": 20,
    "road": {"type": "onramp", "lanes": 3, "length_m": 1200,
             "ramp": {"merge_x_m": 250, "accel_lane_length_m": 120, "demand_vph": 700},
             "bottleneck": {"start_x_m": 1000, "length_m": 150, "speed_limit_mps": 9.0}},
    "traffic": {"demand_vph_per_lane": [1900, 2000, 2100], "warmup_s": 60,
                "mix": {"car": 0.7, "truck": 0.2, "motorcycle": 0.1}},
    "ego": {"lane": 1, "start_x_m": 500},
})
BRAKE = EgoCommand(acceleration=-2.0)


def lane_switches(scenes) -> int:
    lanes: dict[int, list[int]] = {}
    for s in scenes:
        for vid, lane in zip(s.ids.tolist(), s.lane.tolist()):
            if vid != s.ego_id:
                lanes.setdefault(vid, []).append(lane)
    return sum(int(np.count_nonzero(np.diff(v))) for v in lanes.values())


@pytest.mark.slow
def test_a_main_line_through_branch_continuations_is_one_uninterrupted_simulation():
    world = SumoBackend(SCENARIO)
    try:
        with nodes.NodeRunner(2) as runner:
            first = runner.reset(world, 5)
            straight = [first.result()] + runner.advance(first.handle(), [KEEP] * 40).result()
            again = runner.reset(world, 5)
            chain, live = [again.result()], again.handle()
            for _ in range(4):  # 4 decisions: keep (continued after 10 steps) and brake
                tickets = [live.branch(), live.branch()]
                keep, brake = runner.submit_group(tickets, [[KEEP] * 15, [BRAKE] * 15], [10, None])
                assert brake.snapshot() is None and len(keep.result()) == 15
                assert max_diff(keep.result(), brake.result()) > 0.0  # the plans differ
                with pytest.raises(RuntimeError, match="played its branches"):
                    live.branch()
                chain += keep.result()[:10]
                live = keep.snapshot()
                s10 = keep.result()[9]
                assert (live.ego_state.x_m, live.ego_state.y_m) == tuple(s10.xy[s10.ego_index].tolist())
            assert len(chain) == len(straight) == 41
            assert max_diff(chain, straight) == 0.0  # bit for bit
            # and the traffic changed lanes meanwhile (a reload restarts a change under way:
            # `epgsim bench reload` measures it)
            assert lane_switches(straight) >= 2
    finally:
        world.close()


@pytest.mark.slow
def test_branches_and_continuations_are_exact_with_1_and_2_workers():
    world = SumoBackend(SCENARIO)
    plans = [[KEEP] * 8, [BRAKE] * 8, [EgoCommand(acceleration=0.5, lane_change=1)] + [KEEP] * 7]
    out = []
    try:
        for workers in (1, 2):
            with nodes.NodeRunner(workers) as runner:
                first = runner.reset(world, 9)
                h = first.handle()
                runner.advance(h, [KEEP] * 3).result()
                played = runner.submit_group([h.branch() for _ in plans], plans, [4, 4, None])
                cont = runner.advance(played[1].snapshot(), [KEEP] * 4).result()
                out.append(([p.result() for p in played], cont))
                played[0].snapshot().close()
        (a, ca), (b, cb) = out
        for x, y in zip(a, b):
            assert max_diff(x, y) == 0.0
        assert max_diff(ca, cb) == 0.0
        assert max_diff(ca, a[1][4:]) > 0.0  # braking after 4 steps differs from keeping ...
        # ... and keeping from the snapshot is the branch that kept all along
        with nodes.NodeRunner(1) as runner:
            first = runner.reset(world, 9)
            h = first.handle()
            runner.advance(h, [KEEP] * 3).result()
            brake_then_keep = runner.submit_group([h.branch()], [[BRAKE] * 4 + [KEEP] * 4], [None])[0]
            assert max_diff(brake_then_keep.result()[4:], ca) == 0.0
    finally:
        world.close()


@pytest.fixture
def no_kill(monkeypatch):
    """Fails the test if `NodeRunner.close` had to kill a process tree (a node left running)."""
    killed, kill = [], nodes.os.killpg
    monkeypatch.setattr(nodes.os, "killpg", lambda *a: (killed.append(a), kill(*a)))
    yield killed
    assert killed == []


@pytest.mark.slow
def test_a_failing_branch_is_reported_and_nothing_is_left_running(no_kill):
    world = SumoBackend(SCENARIO)
    try:
        runner = nodes.NodeRunner(2)
        first = runner.reset(world, 3)
        h = first.handle()
        # the second plan fails after its snapshot's node was forked, the third before
        played = runner.submit_group([h.branch(), h.branch(), h.branch()],
                                     [[KEEP] * 3, [KEEP, KEEP, "not a command"], [KEEP, "no"]], [2, 2, None])
        with pytest.raises(RuntimeError, match="branch process failed"):
            played[0].result()
        roots = list(runner._roots)
        runner.close()
        assert [p.exitcode for p in roots] == [0]  # the root ended on its own: its tree was empty
        assert list(world.workdir.glob("n-*.sock")) == []  # every node exited
    finally:
        world.close()


@pytest.mark.slow
def test_a_long_chain_of_continuations_does_not_grow_the_stack(no_kill, monkeypatch):
    """300 generations of nodes, each the continuation of a branch of the one before (a run of
    300 decisions): each is served from the top of its process's stack, not from inside its
    parent's job, or Python's recursion limit (1000 frames) would end the chain."""
    import sys

    monkeypatch.setattr(nodes, "JOB_TIMEOUT_S", 30.0)  # a node that hangs fails the test soon
    world = SumoBackend(SCENARIO)
    try:
        with nodes.NodeRunner(1) as runner:
            first = runner.reset(world, 3)
            live = first.handle()
            for _ in range(300):
                (b,) = runner.submit_group([live.branch()], [[KEEP]], [1])
                live = b.snapshot()
            assert sys.getrecursionlimit() <= 1000 * 2
            assert len(runner.advance(live, [KEEP]).result()) == 1
            roots = list(runner._roots)
        assert [p.exitcode for p in roots] == [0]
    finally:
        world.close()


@pytest.mark.slow
def test_jobs_of_one_node_go_one_at_a_time():
    world = SumoBackend(SCENARIO)
    try:
        with nodes.NodeRunner(2) as runner:
            h = runner.reset(world, 3).handle()
            moving = runner.advance(h, [KEEP] * 3)
            for start in (lambda: runner.advance(h, [KEEP]), h.branch):
                with pytest.raises(RuntimeError, match="advance under way"):
                    start()
            assert len(moving.result()) == 3
            assert len(runner.advance(h, [KEEP]).result()) == 1  # after the result: fine
    finally:
        world.close()


def test_lateral_stats_of_bench_reload_on_a_hand_built_track():
    from epgsim.bench import _lateral_stats
    from epgsim.sim.base import Scene

    def scene(t, y1, lane1):  # the ego (never counted) moves sideways too
        return Scene(t=t, ids=np.array([0, 1]), category=np.zeros(2, np.int8),
                     xy=np.array([[0.0, 5.0 * t], [10.0, y1]]), velocity=np.zeros((2, 2)), heading=np.zeros(2),
                     size=np.ones((2, 2)), lane=np.array([0, lane1], np.int16))

    scenes = [scene(0.0, 1.85, 0), scene(0.2, 2.05, 0), scene(0.4, 2.45, 1), scene(0.6, 1.85, 0)]
    # vehicle 1: lanes 0 0 1 0 (2 switches), moves 0.2, 0.4, 0.6 m (2 over 0.3 m), largest 0.6
    assert _lateral_stats(scenes) == (2, 2, 0.6)


@pytest.mark.slow
def test_a_work_directory_too_long_for_a_socket_path_still_works(tmp_path):
    deep = tmp_path / ("d" * 60) / ("e" * 60)
    deep.mkdir(parents=True)
    world = SumoBackend(SCENARIO, workdir=deep)
    try:
        with nodes.NodeRunner(1) as runner:
            first = runner.reset(world, 3)
            h = first.handle()
            assert h.address.startswith("\0")  # Linux's abstract socket namespace
            assert len(runner.advance(h, [KEEP] * 2).result()) == 2
            (b,) = runner.submit_group([h.branch()], [[KEEP] * 3], [2])
            assert len(b.result()) == 3 and b.snapshot().address.startswith("\0")
    finally:
        world.close()


@pytest.mark.slow
def test_a_closed_loop_that_fails_midway_leaves_no_process_behind(no_kill):
    import multiprocessing

    from epgsim.closedloop import closed_loop
    from epgsim.predict.base import ConstantVelocityPredictor
    from planners.base import load_planner

    sc = parse_scenario({
        "name": "tiny_fail", "backend": "sumo", "seed": 2, "duration_s": 10,
        "road": {"type": "straight", "lanes": 3, "length_m": 800},
        "traffic": {"demand_vph_per_lane": [1500, 1600, 1700], "warmup_s": 30},
        "ego": {"lane": 1, "start_x_m": 350},
        "plans": [{"name": "keep", "kind": "keep"}, {"name": "decelerate", "kind": "decelerate"}],
    })
    calls = []
    cv = ConstantVelocityPredictor().predict

    def flaky(window, plans):
        calls.append(1)
        if len(calls) == 3:
            raise ValueError("predictor broke")
        return cv(window, plans)

    with pytest.raises(ValueError, match="predictor broke"):
        closed_loop(sc, 2, load_planner(None, sc), "library", {"cv": flaky}, ("cv", "keep", "oracle"), workers=2)
    assert len(calls) == 3
    assert multiprocessing.active_children() == []  # the root (and with it its tree) is gone ...
    # ... on its own (`no_kill`), and so it is when the predictors fail to load during the warm-up

    def broken_loader():
        raise ValueError("no checkpoint")

    with pytest.raises(ValueError, match="no checkpoint"):
        closed_loop(sc, 2, load_planner(None, sc), "library", broken_loader, ("cv", "keep"), workers=2)


@pytest.mark.slow
def test_the_generators_forked_branch_is_the_uninterrupted_continuation():
    from epgsim.data.episodes import play_branch
    from epgsim.sim.sumo import SumoError

    cmds = [BRAKE] * 4 + [KEEP] * 6
    a, b = SumoBackend(SCENARIO), SumoBackend(SCENARIO)
    try:
        a.reset(5)
        a.go_on_in_memory()
        main = [a.step(KEEP) for _ in range(5)]
        branch = play_branch(a, cmds)  # a forked child plays it; `a` is left as it was
        after = [a.step(c) for c in cmds]
        assert max_diff(branch, after) == 0.0
        b.reset(5)
        b.go_on_in_memory()
        straight = [b.step(KEEP) for _ in range(5)] + [b.step(c) for c in cmds]
        assert max_diff(main + after, straight) == 0.0  # the branch changed nothing of the main line
        with pytest.raises(SumoError, match="right after reset"):
            b.go_on_in_memory()
        c = SumoBackend(SCENARIO)
        try:
            c.reset(5)
            b.step(KEEP)  # reloads b: what is loaded is no longer c's warm-up
            with pytest.raises(SumoError, match="right after reset"):
                c.go_on_in_memory()
        finally:
            c.close()
    finally:
        a.close()
        b.close()
