"""The four EPG-MGCN graphs on hand-built scenes, exact values (epgsim.predict.graphs)."""

import numpy as np
import pytest
import torch

from epgsim.predict import graphs as g
from epgsim.predict import graphs_torch as gt

# Current positions (last step) and moving directions of a 4-agent scene:
#   0 ego (0, 0) +x;  1 (4, 3) +x (ahead-left of the ego);  2 (-6, 0) +x (behind the ego);
#   3 (0, -8) +y (right of the ego, heading left, towards it).
# Each moved 1 m along its direction over the previous step (5 m/s at 0.2 s).
POS = np.array([[0.0, 0.0], [4.0, 3.0], [-6.0, 0.0], [0.0, -8.0]])
DIR = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
HIST = np.stack([POS - DIR, POS], axis=1)  # (4, 2, 2): steps t-1, t
VALID = np.ones((4, 2), bool)
CATEGORY = np.array([0, 1, 0, 1])
PLAN_AHEAD = np.stack([np.linspace(1.6, 40.0, 25), np.zeros(25)], 1)  # ends at (40, 0)
PLAN_LEFT = np.stack([np.zeros(25), np.linspace(1.2, 30.0, 25)], 1)  # ends at (0, 30)


def last(e):
    return e[..., -1, :, :]


def test_moving_direction_forward_then_backward_and_fallbacks():
    hist = np.array([
        [[0, 0], [1, 0], [1, 1]],  # turns left: forward differences, backward at the last step
        [[0, 0], [0, 0.01], [0, 0.01]],  # stopped (0.05 m/s): +x
        [[5, 5], [9, 9], [7, 3]],  # seen only at the middle step: no displacement -> +x
    ], float)
    valid = np.array([[1, 1, 1], [1, 1, 1], [0, 1, 0]], bool)
    d = g.moving_direction(hist, valid)
    np.testing.assert_array_equal(d[0], [[1, 0], [0, 1], [0, 1]])
    np.testing.assert_array_equal(d[1], [[1, 0], [1, 0], [1, 0]])
    np.testing.assert_array_equal(d[2, 1], [1, 0])
    # a vehicle moving backwards along -x keeps its direction
    back = np.array([[[0, 0], [-1, 0]]], float)
    np.testing.assert_array_equal(g.moving_direction(back, np.ones((1, 2), bool))[0, -1], [-1, 0])


def test_distance_graph_exact():
    e = last(g.distance_graph(HIST, VALID))
    expected = np.array([
        [0, 1 / 5, 1 / 6, 1 / 8],
        [1 / 5, 0, 0, 0],  # 1-2 is sqrt(109) > 10 m, 1-3 sqrt(137) > 10 m
        [1 / 6, 0, 0, 1 / 10],  # 2-3 is exactly 10 m: included
        [1 / 8, 0, 1 / 10, 0],
    ])
    np.testing.assert_allclose(e, expected, rtol=0, atol=1e-12)
    assert np.all(e == e.T)


def test_visibility_graph_exact_and_directed():
    e = last(g.visibility_graph(HIST, VALID))
    expected = np.array([
        [0, 4 / 25, 0, 0],  # the ego sees 1 (cos 0.8 / 5 m); 2 behind, 3 exactly abeam (dot 0)
        [0, 0, 0, 0],  # 1 is ahead of everybody
        [1 / 6, 10 / 109, 0, 6 / 100],  # 2 (behind) sees all three
        [1 / 8, 11 / 137, 8 / 100, 0],  # 3 faces +y: all three are ahead of it
    ])
    np.testing.assert_allclose(e, expected, rtol=0, atol=1e-12)
    assert e[2, 0] > 0 and e[0, 2] == 0  # the one behind sees the one ahead, not vice versa


def test_planning_graph_links_only_agents_heading_to_the_planned_final_position():
    ahead = g.planning_graph(HIST, VALID, PLAN_AHEAD)
    expected = np.zeros((4, 4))
    expected[[1, 2], 0] = 1  # 1 and 2 drive towards (40, 0); 3 heads +y; the ego has no edge
    np.testing.assert_array_equal(ahead[-1], expected)
    np.testing.assert_array_equal(ahead[0], expected)  # also at the previous step
    left = last(g.planning_graph(HIST, VALID, PLAN_LEFT))
    expected = np.zeros((4, 4))
    expected[3, 0] = 1  # only 3 heads towards (0, 30)
    np.testing.assert_array_equal(left, expected)


def test_planning_graph_beta_boundary():
    # one agent at the origin heading +x, the ego elsewhere; final plan point at 19 / 21 degrees
    hist = np.array([[[-50, -50], [-49, -50]], [[-1, 0], [0, 0]]], float)
    valid = np.ones((2, 2), bool)
    for deg, linked in ((19.0, 1.0), (21.0, 0.0), (-19.0, 1.0)):
        end = 30 * np.array([np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))])
        plan = np.repeat(end[None], 25, 0)
        assert last(g.planning_graph(hist, valid, plan))[1, 0] == linked, deg
    plan = np.repeat(np.array([[30.0, 30 * np.tan(np.deg2rad(21))]]), 25, 0)
    assert last(g.planning_graph(hist, valid, plan, beta_deg=22.0))[1, 0] == 1.0


def test_category_graph_exact():
    e = last(g.category_graph(CATEGORY, VALID))
    expected = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0]], float)
    np.testing.assert_array_equal(e, expected)


def test_absent_and_padded_agents_get_no_edges():
    hist = np.concatenate([HIST, [[[1.0, 0.5], [2.0, 0.5]], [[0.5, 1.0], [1.5, 1.0]]]], 0)  # 4, 5 near the ego
    cat = np.array([0, 1, 0, 1, 0, 0])
    valid = np.ones((6, 2), bool)
    valid[4, 1] = False  # agent 4 gone at the last step
    mask = np.array([1, 1, 1, 1, 1, 0], bool)  # agent 5 is padding
    graphs = g.build_graphs(hist, valid, cat, PLAN_AHEAD, agent_mask=mask)
    ref = g.build_graphs(HIST, VALID, CATEGORY, PLAN_AHEAD)
    for name, e in graphs.items():
        assert not e[:, 5, :].any() and not e[:, :, 5].any(), name
        assert not e[1, 4, :].any() and not e[1, :, 4].any(), name
        assert e[0, 4].any() or e[0, :, 4].any() or name == "planning", name  # 4 present at step 0
        np.testing.assert_array_equal(e[1, :4, :4], ref[name][1], err_msg=name)


def test_normalisation_columns_sum_to_one_exact():
    a = g.normalize_adjacency(last(g.distance_graph(HIST, VALID)))
    # E + I column sums: 1 + 1/5 + 1/6 + 1/8 = 179/120, 6/5, 38/30, 49/40
    expected = np.array([
        [120 / 179, 1 / 6, 5 / 38, 5 / 49],
        [24 / 179, 5 / 6, 0, 0],
        [20 / 179, 0, 30 / 38, 4 / 49],
        [15 / 179, 0, 3 / 38, 40 / 49],
    ])
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.sum(axis=0), 1.0, atol=1e-12)  # columns (the paper's sum_i)
    assert not np.allclose(a.sum(axis=1), 1.0)  # rows do not
    # the identity term: an isolated node keeps exactly itself
    iso = g.normalize_adjacency(np.zeros((3, 3)))
    np.testing.assert_array_equal(iso, np.eye(3))


def test_two_hops_planning_closed_form():
    e = last(g.planning_graph(HIST, VALID, PLAN_AHEAD))  # agents 1, 2 -> ego: column 0 sum 3
    hops = g.hop_matrices(g.normalize_adjacency(e), 2)
    a1, a2 = hops[0], hops[1]
    exp1 = np.eye(4)
    exp1[:, 0] = [1 / 3, 1 / 3, 1 / 3, 0]
    np.testing.assert_allclose(a1, exp1, atol=1e-12)
    exp2 = np.eye(4)
    exp2[:, 0] = [1 / 9, 1 / 3 + 1 / 9, 1 / 3 + 1 / 9, 0]  # a_i0 a_00 + a_ii a_i0
    np.testing.assert_allclose(a2, exp2, atol=1e-12)
    np.testing.assert_allclose(a2.sum(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(a2, a1 @ a1, atol=1e-12)


def test_batch_dimensions():
    hist = np.stack([HIST, HIST[:, :, ::-1]])  # (2, 4, 2, 2)
    valid = np.stack([VALID, VALID])
    plans = np.stack([PLAN_AHEAD, PLAN_LEFT])
    out = g.build_graphs(hist, valid, np.stack([CATEGORY, CATEGORY]), plans)
    for name, e in out.items():
        assert e.shape == (2, 2, 4, 4), name
        single = g.build_graphs(hist[1], valid[1], CATEGORY, plans[1])[name]
        np.testing.assert_allclose(e[1], single, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(out["planning"][0], g.planning_graph(HIST, VALID, PLAN_AHEAD))


def test_torch_mirror_matches_numpy():
    rng = np.random.default_rng(3)
    b, n, t = 3, 7, 16
    hist = rng.normal(0, 12, (b, n, t, 2)).cumsum(2) * 0.2
    hist[0, 2] = hist[0, 2, :1]  # a stopped agent
    valid = rng.random((b, n, t)) > 0.2
    cat = rng.integers(0, 3, (b, n))
    plans = rng.normal(0, 20, (b, 25, 2))
    ref = g.build_graphs(hist, valid, cat, plans)
    th = torch.tensor(hist, dtype=torch.float64)
    tv = torch.tensor(valid)
    dirs = gt.moving_direction(th, tv)
    np.testing.assert_allclose(dirs.numpy(), g.moving_direction(hist, valid), atol=1e-9)
    got = {
        "distance": gt.distance_graph(th, tv),
        "visibility": gt.visibility_graph(th, tv, dirs),
        "planning": gt.planning_graph(th, tv, torch.tensor(plans), dirs),
        "category": gt.category_graph(torch.tensor(cat), tv, torch.float64),
    }
    for name in ref:
        np.testing.assert_allclose(got[name].numpy(), ref[name], atol=1e-9, err_msg=name)
        a = g.normalize_adjacency(ref[name])
        hop = gt.hop_operator(got[name], 2).numpy()
        np.testing.assert_allclose(hop[..., :n], a, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(hop[..., n:], a @ a, atol=1e-9, err_msg=name)


def test_graphs_module_does_not_import_torch():
    import subprocess
    import sys

    code = "import sys, epgsim.predict.graphs; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("beta", [0.0, 180.0])
def test_planning_beta_extremes(beta):
    e = last(g.planning_graph(HIST, VALID, PLAN_AHEAD, beta_deg=beta))
    if beta == 0.0:
        assert e[2, 0] == 1 and e[1, 0] == 0  # only the exactly aligned agent 2
    else:
        assert e[1:, 0].all()
