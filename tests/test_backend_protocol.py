"""Both backends implement every member of the `Backend` protocol (epgsim/sim/base.py) with its
signature; highway-env's closed-loop no-ops change none of its Scenes; SUMO's
`configure_closed_loop` and `continue_from` do what the attributes and `adopt` did."""

import inspect
import math

import numpy as np
import pytest
from backend_checks import TINY_ONRAMP, play

from epgsim.scenario import parse_scenario
from epgsim.sim.base import BACKEND_MEMBERS, KEEP, Backend, EgoCommand
from epgsim.sim.highway import HighwayBackend
from epgsim.sim.sumo import SumoBackend, SumoError

HW = parse_scenario({
    "name": "tiny-hw", "backend": "highway_env",
    "road": {"lanes": 3, "length_m": 2000},
    "traffic": {"preset": "moderate", "warmup_s": 2, "mix": {"car": 0.8, "truck": 0.15, "motorcycle": 0.05}},
    "ego": {"lane": 1, "start_x_m": 800},
})
SUMO = parse_scenario(TINY_ONRAMP)
ARRAYS = ("ids", "category", "xy", "velocity", "heading", "size", "lane", "collisions", "teleports")
COMMANDS = [KEEP] * 4 + [EgoCommand(acceleration=1.5, lane_change=1)] * 4 + [EgoCommand(acceleration=-2.5)] * 4


def same_scenes(a, b) -> bool:
    """Every array of every Scene equal, bit for bit."""
    return len(a) == len(b) and all(
        x.t == y.t and all(np.array_equal(getattr(x, k), getattr(y, k)) for k in ARRAYS) for x, y in zip(a, b))


@pytest.fixture(scope="module")
def sumo():
    b = SumoBackend(SUMO)
    yield b
    b.close()


def test_protocol_members_are_the_ones_the_closed_loop_uses():
    assert {"forks_live", "scene_radius_m", "configure_closed_loop", "drop_far_ahead", "snapshot", "rebase",
            "continue_from", "discard", "go_on_in_memory", "bare_step", "activate", "adopt",
            "origin_file"} <= set(BACKEND_MEMBERS)


@pytest.mark.parametrize("kind", ["highway_env", "sumo"])
def test_both_backends_implement_every_member_with_its_signature(kind, sumo):
    b = HighwayBackend(HW) if kind == "highway_env" else sumo
    try:
        missing = set(BACKEND_MEMBERS) - set(dir(b))
        assert not missing, f"{type(b).__name__} lacks {sorted(missing)}"
        assert isinstance(b, Backend) and b.name == kind
        for m in BACKEND_MEMBERS:
            spec = inspect.getattr_static(Backend, m, None)
            if callable(spec):
                want = list(inspect.signature(spec).parameters)
                assert list(inspect.signature(getattr(type(b), m)).parameters) == want, m
            elif isinstance(spec, property):
                assert isinstance(inspect.getattr_static(type(b), m), property), m
        assert isinstance(type(b).forks_live, bool)  # a class attribute
        assert b.scene_radius_m == math.inf and b.origin_file is None  # defaults; never reset
    finally:
        if kind == "highway_env":
            b.close()


def test_forks_live():
    assert SumoBackend.forks_live is True and HighwayBackend.forks_live is False


def _hw_run(with_no_ops: bool):
    b = HighwayBackend(HW)
    if with_no_ops:
        b.configure_closed_loop(300.0, 350.0, 100.0)
    scenes = [b.reset(5)]
    if with_no_ops:
        b.go_on_in_memory()
        b.activate()
        b.scene_radius_m = 10.0  # ignored: the Scenes hold the whole window
    x0 = b.ego_state.x_m
    for i, c in enumerate(COMMANDS):
        scenes.append(b.step(c))
        if with_no_ops and i == 3:
            assert b.drop_far_ahead(x0) == 0
            b.rebase()
            assert b.origin_file is None
            b.snapshot().discard()
    if with_no_ops:  # the closed loop's continuation: a snapshot goes on in place of ``b``
        snap = b.snapshot()
        other = b.snapshot()
        assert b.continue_from(other, last=False) is other and b.ego_state is not None
        other.close()
        b = b.continue_from(snap, last=True)
        assert b is snap
    scenes += play(b, COMMANDS)
    b.close()
    return scenes


@pytest.mark.slow
def test_highway_env_no_ops_change_no_scene():
    assert same_scenes(_hw_run(False), _hw_run(True))


@pytest.mark.slow
def test_highway_env_adopt_takes_over_a_copy():
    a = HighwayBackend(HW)
    a.reset(2)
    b = a.branch()
    play(a, COMMANDS)
    want = play(a.snapshot(), COMMANDS)
    b.adopt(a)
    a.close()
    assert same_scenes(play(b, COMMANDS), want)
    b.close()


@pytest.mark.slow
def test_sumo_configure_closed_loop_sets_the_world_and_guards_pruning():
    runs = []
    for how in ("attributes", "configure"):
        b = SumoBackend(SUMO, collisions="ego")
        if how == "attributes":
            b.prune_behind_m, b.far_ahead_m, b.scene_radius_m = 150.0, 200.0, 60.0
        else:
            b.configure_closed_loop(150.0, 200.0, 60.0)
        scenes = [b.reset(4)] + play(b, COMMANDS)
        x0 = b.ego_state.x_m
        assert b.drop_far_ahead(x0) > 0
        runs.append(scenes + play(b, COMMANDS))
        if how == "configure":
            b.configure_closed_loop(150.0, 400.0, 80.0)  # the same pruning: allowed after reset
            assert (b.far_ahead_m, b.scene_radius_m) == (400.0, 80.0)
            with pytest.raises(SumoError, match="prune_behind_m"):
                b.configure_closed_loop(100.0, 200.0, 60.0)
            c = b.branch()
            with pytest.raises(SumoError, match="prune_behind_m"):
                c.configure_closed_loop(math.inf, 200.0, 60.0)
            c.close()
        b.close()
    assert same_scenes(*runs)
    b = SumoBackend(SUMO)
    b.configure_closed_loop(math.inf, math.inf, math.inf)  # nothing pruned, nothing dropped
    assert (b.prune_behind_m, b.far_ahead_m, b.scene_radius_m) == (None, None, math.inf)
    b.close()


@pytest.mark.slow
def test_sumo_continue_from_goes_on_from_the_snapshot():
    b = SumoBackend(SUMO)
    b.reset(7)
    play(b, COMMANDS[:3])
    branch = b.branch()
    play(branch, COMMANDS)
    snap, twin = branch.snapshot(), branch.snapshot()
    branch.close()
    want = play(twin, COMMANDS)
    twin.close()
    ahead = b.snapshot()
    before = play(ahead, COMMANDS)  # what ``b`` itself goes on to, undisturbed
    ahead.close()
    h = b.continue_from(snap, last=False)  # another group still goes on from ``b``
    assert h is not b and not snap.origin_file
    assert same_scenes(play(h, COMMANDS), want)
    assert same_scenes(play(b, COMMANDS), before)
    h.close()
    snap2, ahead = b.snapshot(), b.snapshot()
    again = play(ahead, COMMANDS)
    ahead.close()
    g = b.continue_from(snap2, last=True)
    assert g is b and same_scenes(play(g, COMMANDS), again)
    g.close()
