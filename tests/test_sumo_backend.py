"""SUMO backend on a small on-ramp road (3 lanes, 1 km): determinism, exact branching, reaction."""

import numpy as np
import pytest
from backend_checks import TINY_ONRAMP, follower_of_ego, max_diff, play

from epgsim.scenario import parse_scenario
from epgsim.sim.base import KEEP, Category, EgoCommand
from epgsim.sim.sumo import PRUNE_EVERY, SumoBackend

SCENARIO = parse_scenario(TINY_ONRAMP)


@pytest.fixture(scope="module")
def env():
    b = SumoBackend(SCENARIO)
    b.reset(3)
    for _ in range(5):
        b.step(KEEP)
    yield b
    b.close()






@pytest.mark.slow
def test_determinism_same_seed_same_tracks():
    runs = []
    for _ in range(2):
        b = SumoBackend(SCENARIO)
        runs.append([b.reset(11)] + play(b, [KEEP] * 15))
        b.close()
    assert max_diff(*runs) == 0.0
    assert len(runs[0][0]) > 20


@pytest.mark.slow
def test_exact_and_independent_branching(env):
    b1, b2 = env.branch(), env.branch()
    cmds = [EgoCommand(acceleration=-1.0)] * 10 + [EgoCommand(acceleration=0.5, lane_change=1)] + [EgoCommand(acceleration=0.5)] * 14
    r1 = play(b1, cmds[:12])
    play(env, [KEEP] * 3)  # stepping the parent in between changes neither branch
    r1 += play(b1, cmds[12:])
    r2 = play(b2, cmds)
    assert max_diff(r1, r2) == 0.0
    b3 = b1.branch()  # a branch of a branch is exact too
    assert max_diff(play(b3, [KEEP] * 5), play(b1, [KEEP] * 5)) == 0.0
    for b in (b1, b2, b3):
        b.close()




def test_follower_reacts_to_braking(env):
    scene = env.branch().step(KEEP)
    fid = follower_of_ego(scene)
    brake, keep = env.branch(), env.branch()
    sb = play(brake, [EgoCommand(acceleration=-2.0)] * 25)[-1]
    sk = play(keep, [EgoCommand(acceleration=0.0)] * 25)[-1]
    back = sk.xy[sk.index_of(fid), 0] - sb.xy[sb.index_of(fid), 0]
    assert back >= 5.0, back
    brake.close()
    keep.close()


def test_classes_and_sizes_present(env):
    scene = env.branch().step(KEEP)
    cats = set(scene.category.tolist())
    assert cats == {Category.CAR, Category.TRUCK, Category.MOTORCYCLE}
    trucks = scene.size[scene.category == Category.TRUCK, 0]
    motos = scene.size[scene.category == Category.MOTORCYCLE]
    assert trucks.min() >= 12.0 and trucks.max() <= 16.0
    assert np.allclose(motos, [2.2, 0.8])
    e = scene.ego_index
    assert scene.ids[e] == 0 and np.allclose(scene.size[e], [4.8, 1.9])


def test_ego_in_middle_of_traffic_and_world_frame(env):
    scene = env.branch().step(KEEP)
    e = scene.ego_index
    ex, ey = scene.xy[e]
    assert ey == pytest.approx(SCENARIO.road.lanes * 3.7 - 1.5 * 3.7)  # lane 1 centre
    assert scene.lane[e] == 1
    lane = scene.lane == 1
    assert (lane & (scene.xy[:, 0] > ex)).any() and (lane & (scene.xy[:, 0] < ex)).any()
    main = scene.lane < SCENARIO.road.lanes
    assert (scene.xy[main, 1] > 0).all() and (scene.xy[main, 1] < 3 * 3.7).all()
    assert (np.abs(scene.heading[main]) < 0.3).all()


def test_ego_lane_change_is_executed_and_smooth(env):
    b = env.branch()
    s0 = b.step(KEEP)
    y0 = s0.xy[s0.ego_index, 1]
    scenes = play(b, [EgoCommand(acceleration=0.0, lane_change=-1, lane_change_s=3.0)] + [EgoCommand(acceleration=0.0)] * 16)
    ys = np.array([s.xy[s.ego_index, 1] for s in scenes])
    assert ys[-1] == pytest.approx(y0 - 3.7)
    assert np.all(np.diff(ys) <= 1e-9) and np.abs(np.diff(ys)).max() < 0.8
    assert scenes[-1].lane[scenes[-1].ego_index] == 2
    b.close()


def test_ego_collision_reported(env):
    """Drive the ego into its leader at full throttle: the collision must show in the Scene."""
    b = env.branch()
    hits = []
    for _ in range(60):
        s = b.step(EgoCommand(acceleration=2.0))
        hits += [tuple(p) for p in s.collisions.tolist() if 0 in p]
        if hits:
            break
    assert hits, "ego rammed its leader without a collision being reported"
    b.close()


def _pruned(seed: int, prune_m: float | None) -> SumoBackend:
    b = SumoBackend(SCENARIO, collisions="ego")
    b.prune_behind_m = prune_m
    b.reset(seed)
    return b


@pytest.mark.slow
def test_pruning_takes_out_vehicles_behind_and_branches_stay_exact():
    import libsumo

    b = _pruned(3, 150.0)
    scenes, on_grid = [], []
    for _ in range(PRUNE_EVERY):
        scenes.append(b.step(KEEP))
        on_grid.append(round(libsumo.simulation.getTime() / 0.2) % PRUNE_EVERY == 0)
    for _ in range(PRUNE_EVERY):
        scenes.append(b.step(KEEP))
        on_grid.append(round(libsumo.simulation.getTime() / 0.2) % PRUNE_EVERY == 0)
    assert sum(on_grid) == 2  # pruned on a grid of simulation time, every PRUNE_EVERY steps
    behind_off_grid = 0
    for s, grid in zip(scenes, on_grid):
        ego_x = s.xy[s.ego_index, 0]
        front = s.xy[:, 0] + s.size[:, 0] / 2  # headings are small: front bumper ~ centre + L/2
        if grid:
            assert (front >= ego_x - 150.0 - 0.5).all()
        else:
            behind_off_grid += int((front < ego_x - 150.0 - 0.5).sum())
    assert behind_off_grid > 0  # between grid steps a vehicle that fell behind stays a while
    unpruned = SumoBackend(SCENARIO, collisions="ego")
    unpruned.reset(3)
    full = [unpruned.step(KEEP) for _ in range(PRUNE_EVERY)]
    k = on_grid.index(True)
    assert len(full[k]) > len(scenes[k])  # something was taken out
    unpruned.close()
    c1, c2 = b.branch(), b.branch()
    cmds = [EgoCommand(acceleration=-2.0)] * 8 + [KEEP] * 4
    r1 = play(c1, cmds)
    play(b, [KEEP] * 2)  # the parent moves on between the two branches
    assert max_diff(r1, play(c2, cmds)) == 0.0
    for h in (b, c1, c2):
        h.close()


@pytest.mark.slow
def test_sumo_collision_check_off_same_motion():
    a = SumoBackend(SCENARIO, collisions="all")
    e = SumoBackend(SCENARIO, collisions="ego")
    runs = []
    for h in (a, e):
        runs.append([h.reset(5)] + play(h, [KEEP] * 10 + [EgoCommand(acceleration=-3.0)] * 10))
        h.close()
    assert max_diff(*runs) == 0.0
    with pytest.raises(ValueError, match="collisions"):
        SumoBackend(SCENARIO, collisions="some")


def test_rebase_then_branch_is_exact(env):
    h = env.branch()
    play(h, [EgoCommand(acceleration=0.5)] * 3)
    h.rebase()
    assert not h._log  # its present state is its origin now
    c = h.branch()
    cmds = [EgoCommand(acceleration=-1.0)] * 6
    assert max_diff(play(h, cmds), play(c, cmds)) == 0.0
    for x in (h, c):
        x.close()


def test_reseeded_branch_starts_from_the_same_state_with_other_noise(env):
    """`SumoBackend.reseeded`: the same vehicles where they were, other driver noise from then
    on; its own branches are exact among themselves; the parent's future is untouched."""
    plain, other = env.branch(), env.reseeded(12345)
    assert other._args[other._args.index("--seed") + 1] == "12345"
    assert env._args[env._args.index("--seed") + 1] == "3"  # the parent keeps its seed
    a, b = play(plain, [KEEP] * 25), play(other, [KEEP] * 25)

    def apart(sa, sb):  # largest position difference of the vehicles in both scenes [m]
        common, ia, ib = np.intersect1d(sa.ids, sb.ids, return_indices=True)
        assert len(common) > 20
        return float(np.abs(sa.xy[ia] - sb.xy[ib]).max())

    assert apart(a[0], b[0]) < 0.5  # one step on, nearly the same place
    assert apart(a[-1], b[-1]) > 0.0  # but other futures
    c1, c2 = other.branch(), other.branch()
    assert max_diff(play(c1, [KEEP] * 5), play(c2, [KEEP] * 5)) == 0.0
    again = env.branch()
    assert max_diff(play(again, [KEEP] * 25), a) == 0.0
    for h in (plain, other, c1, c2, again):
        h.close()


@pytest.mark.slow
def test_worker_processes_play_branches_exactly(env):
    import pickle

    from epgsim.branching import BranchRunner, ProcessBranchRunner

    with pytest.raises(Exception, match="origin"):
        moved = env.branch()
        play(moved, [KEEP])
        pickle.dumps(moved)  # a handle with moves since its origin cannot be sent
    moved.close()
    cmds = [EgoCommand(acceleration=-1.5)] * 5 + [EgoCommand(acceleration=0.0, lane_change=1)] + [KEEP] * 4
    here = BranchRunner().submit(env.branch(), cmds).result()
    # a snapshot taken on the way changes nothing in the branch, and continues like a rebase
    kept = BranchRunner().submit(env.branch(), cmds, snapshot_at=4)
    assert max_diff(kept.result(), here) == 0.0
    snap, ref = kept.snapshot(), env.branch()
    play(ref, cmds[:4])
    ref.rebase()
    assert max_diff(play(snap, [KEEP] * 3), play(ref, [KEEP] * 3)) == 0.0
    origin = snap._origin
    snap.discard()
    assert not origin.exists()
    ref.close()
    with ProcessBranchRunner(2) as runner:
        there = [runner.submit(env.branch(), cmds) for _ in range(3)]
        remote = runner.submit(env.branch(), cmds, snapshot_at=4)
        adopter = env.branch()
        adopter.adopt(remote.snapshot())  # the worker's snapshot, taken over by a handle here
        ref = env.branch()
        play(ref, cmds[:4])
        ref.rebase()
        assert max_diff(play(adopter, [KEEP] * 3), play(ref, [KEEP] * 3)) == 0.0
        assert max_diff(remote.result(), here) == 0.0
        for x in (adopter, ref):
            x.close()
        main_a, main_b = env.branch(), env.branch()
        adv = runner.advance(main_a, cmds[:5]).result()  # played and rebased in a worker, adopted here
        assert max_diff(adv, play(main_b, cmds[:5])) == 0.0
        main_b.rebase()
        assert max_diff(play(main_a, [KEEP] * 3), play(main_b, [KEEP] * 3)) == 0.0
        for p in there:
            assert max_diff(p.result(), here) == 0.0
    for x in (main_a, main_b):
        x.close()


@pytest.mark.slow
def test_group_of_branches_forked_in_a_worker_is_exact(env):
    from epgsim.branching import BranchRunner, ProcessBranchRunner

    plans = [[EgoCommand(acceleration=-2.0)] * 6, [KEEP] * 6,
             [EgoCommand(acceleration=0.5, lane_change=1)] + [EgoCommand(acceleration=0.5)] * 5]
    snaps = [None, 3, 3]
    ref = BranchRunner().submit_group([env.branch() for _ in plans], plans, snaps)
    with ProcessBranchRunner(2) as runner:
        forked = runner.submit_group([env.branch() for _ in plans], plans, snaps)
        for a, b in zip(ref, forked):
            assert max_diff(a.result(), b.result()) == 0.0
        assert forked[0].snapshot() is None
        for a, b in zip(ref[1:], forked[1:]):  # the children's snapshots go on like the ones here
            sa, sb = a.snapshot(), b.snapshot()
            adopter = env.branch()
            adopter.adopt(sb)
            sb.close()
            assert max_diff(play(sa, [KEEP] * 3), play(adopter, [KEEP] * 3)) == 0.0
            assert len(a.result()) == 6
        lone = env.branch()
        with pytest.raises(ValueError):
            runner.submit_group([lone], plans, snaps)
        lone.close()


def test_a_failing_forked_branch_is_reported_and_no_child_is_left(env):
    """When the first branch of a group fails in its forked child, the error reaches the caller
    and no child process is left behind (none running, none unreaped)."""
    import os
    import pickle

    from epgsim.branching.processes import _play_forked

    def children() -> set[int]:  # this process's children, alive or not yet reaped
        me, out = os.getpid(), set()
        for d in os.listdir("/proc"):
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == me:
                        out.add(int(d))
            except (OSError, ValueError, IndexError):
                pass
        return out

    before = children()
    handle = env.branch()
    payload = pickle.dumps(handle)
    handle.close()
    with pytest.raises(RuntimeError, match="forked branch process failed"):
        _play_forked(payload, [[None], [KEEP] * 4, [KEEP] * 4], [None, None, None])
    assert children() == before


@pytest.mark.slow
def test_route_steps_change_nothing_in_the_motion(monkeypatch):
    import epgsim.sim.sumo.backend as sumo_mod  # where `SumoBackend.reset` looks `sumo_args` up

    def with_route_steps(value):
        def args(*a, **k):
            out = sumo_mod_args(*a, **k)
            out[out.index("--route-steps") + 1] = value
            return out
        return args

    sumo_mod_args = sumo_mod.sumo_args
    runs = []
    for value in ("1", "200"):  # epgsim's setting, SUMO's default
        monkeypatch.setattr(sumo_mod, "sumo_args", with_route_steps(value))
        b = SumoBackend(SCENARIO)
        runs.append([b.reset(6)] + play(b, [KEEP] * 40))
        b.close()
    assert max_diff(*runs) == 0.0


def _radius_runs(radius_m: float) -> list[list]:
    """The same 40 steps (hard braking, then full throttle) twice: with the candidates of
    `_after_step`, and forgetting them at every step (every vehicle read)."""
    runs = []
    for candidates in (True, False):
        b = _pruned(4, 150.0)
        b.scene_radius_m = radius_m
        scenes = []
        for c in [EgoCommand(acceleration=-3.0)] * 15 + [EgoCommand(acceleration=2.0)] * 25:
            if not candidates:
                b._candidates = None
            scenes.append(b.step(c))
        runs.append(scenes)
        b.close()
    return runs


@pytest.mark.slow
def test_scenes_of_a_radius_equal_a_full_read_every_step(monkeypatch):
    """Between two full reads only the candidates' positions are read: the Scenes are exactly
    those of reading every vehicle at every step. Without the margin they are not (vehicles
    enter the Scene's span between two full reads in this run)."""
    import epgsim.sim.sumo.reading as sumo  # where `_after_step` looks the margin up

    assert max_diff(*_radius_runs(10.0)) == 0.0
    # a Scene as long as the road: departures (road start, ramp) and arrivals (road end) fall
    # inside the candidates' span, so their bookkeeping between full reads is exercised
    wide = _radius_runs(700.0)
    assert max_diff(*wide) == 0.0
    firsts = [set(s.ids.tolist()) for s in wide[0]]
    assert any(b - a for a, b in zip(firsts, firsts[1:])) and any(a - b for a, b in zip(firsts, firsts[1:]))
    monkeypatch.setattr(sumo, "CANDIDATE_MARGIN_M", 0.0)
    a, b = _radius_runs(10.0)
    assert any(not np.array_equal(x.ids, y.ids) for x, y in zip(a, b))


def _ahead(seed: int, far_m: float | None) -> SumoBackend:
    b = SumoBackend(SCENARIO, collisions="ego")
    b.far_ahead_m = far_m
    b.reset(seed)
    b.step(KEEP)
    return b


@pytest.mark.slow
def test_drop_far_ahead_takes_out_the_vehicles_ahead_and_a_reload_replays_it():
    b = _ahead(3, 150.0)
    x0 = b.ego_state.x_m
    full, dropped, replayed = b.branch(), b.branch(), b.branch()
    cmds = [EgoCommand(acceleration=-1.0)] * 2
    for h in (full, dropped, replayed):
        play(h, cmds)
    before = full.step(KEEP)  # no drop: the reference
    n = dropped.drop_far_ahead(x0)
    after = dropped.step(KEEP)
    front_before = before.xy[:, 0] + before.size[:, 0] / 2
    beyond = set(before.ids[front_before > x0 + 150.0 + 10.0].tolist())  # 10 m: at most one step's travel
    assert n > 0 and beyond
    assert not beyond & set(after.ids.tolist())  # all taken out
    kept = set(after.ids.tolist())
    assert kept <= set(before.ids.tolist())
    gone = set(before.ids.tolist()) - kept
    assert (front_before[np.isin(before.ids, list(gone))] > x0 + 150.0 - 10.0).all()  # only those ahead
    # the drop is part of the handle's simulation: switched out and back in, it is replayed
    replayed.drop_far_ahead(x0)
    r1 = play(dropped, [KEEP] * 4)
    play(b, [KEEP])  # another handle's simulation loaded in between
    r2 = [replayed.step(KEEP)] + play(replayed, [KEEP] * 3)
    assert max_diff([after] + r1[:-1], r2) == 0.0
    off = _ahead(3, None)
    h = off.branch()
    assert h.drop_far_ahead(x0) == 0 and not h._log  # nothing to drop, nothing logged
    for x in (b, full, dropped, replayed, off, h):
        x.close()


@pytest.mark.slow
def test_branches_narrow_after_the_snapshot_in_this_and_worker_processes():
    from epgsim.branching import BranchRunner, ProcessBranchRunner
    from epgsim.branching import play as play_branch

    b = _ahead(3, 150.0)
    cmds = [EgoCommand(acceleration=-1.0)] * 3 + [KEEP] * 3
    narrowed, snap_n = play_branch(b.branch(), cmds, snapshot_at=2, narrow_at=2)
    whole, snap_w = play_branch(b.branch(), cmds, snapshot_at=2)
    assert max_diff(narrowed[:2], whole[:2]) == 0.0
    assert all(len(n) < len(w) for n, w in zip(narrowed[2:], whole[2:]))
    # the snapshot is the state before the drop: both go on alike, with every vehicle
    assert max_diff(play(snap_n, [KEEP] * 3), play(snap_w, [KEEP] * 3)) == 0.0
    plans = [cmds, [KEEP] * 6]
    here = BranchRunner().submit_group([b.branch() for _ in plans], plans, [2, None], narrow_at=2)
    with ProcessBranchRunner(2) as runner:
        there = runner.submit_group([b.branch() for _ in plans], plans, [2, None], narrow_at=2)
        for x, y in zip(here, there):
            assert max_diff(x.result(), y.result()) == 0.0
        assert max_diff(there[0].result(), narrowed) == 0.0
        for p in (here[0], there[0]):
            p.snapshot().discard()
    for x in (b, snap_n, snap_w):
        x.close()


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 6])
def test_ego_appears_with_a_spawned_vehicles_gap_ahead_and_behind(seed):
    # the ego's lane is cleared for the gap a spawned vehicle keeps (minGap + v tau / 2, or the
    # ego's IDM s0 + v0 T / 2), where the vehicles are when the ego appears: until 2026-12-17
    # (commit 33f6194) only 3 m at the warm-up's end was cleared, and the default scenario (seed 105) had a
    # follower 0.28 m behind the ego at t = 0
    sc = SCENARIO
    b = SumoBackend(sc)
    try:
        scene = b.reset(seed)
    finally:
        b.close()
    e = scene.ego_index
    beh, lim = sc.traffic.behaviour, b.limits
    lane = (scene.lane == scene.lane[e]) & (np.arange(len(scene)) != e)
    gaps = np.abs(scene.xy[lane, 0] - scene.xy[e, 0]) - (scene.size[lane, 0] + scene.size[e, 0]) / 2
    need = np.maximum(lim.idm_min_gap_m + scene.velocity[e, 0] * lim.idm_time_headway_s / 2,
                      beh.min_gap_m + scene.velocity[lane, 0] * beh.time_headway_s / 2)
    assert lane.sum() >= 2
    assert (gaps >= need - 0.3).all(), (gaps, need)
