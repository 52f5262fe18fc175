"""The curvilinear world frame of a user's network (`epgsim.curvilinear`), on hand-built lines."""

import math

import numpy as np
import pytest

from epgsim.curvilinear import EXTENSION_M, RouteFrame, offset_polyline


def test_a_straight_line_along_x_is_a_translation():
    f = RouteFrame(np.array([[10.0, 5.0], [110.0, 5.0]]), y_offset_m=1.5)
    w = f.to_world(np.array([[10.0, 5.0], [60.0, 7.0], [110.0, 3.0]]))
    np.testing.assert_allclose(w, [[0.0, 1.5], [50.0, 3.5], [100.0, -0.5]], atol=1e-12)
    assert f.length_m == 100.0


def test_left_of_the_line_is_positive_y_on_a_line_going_north():
    f = RouteFrame(np.array([[0.0, 0.0], [0.0, 50.0]]))
    w = f.to_world(np.array([[-2.0, 10.0], [3.0, 20.0]]))  # west of a northbound line is its left
    np.testing.assert_allclose(w, [[10.0, 2.0], [20.0, -3.0]], atol=1e-12)
    xy, h = f.to_world_pose(np.array([[0.0, 5.0]]), np.array([math.pi / 2]))
    np.testing.assert_allclose(h, [0.0], atol=1e-12)  # driving north = along the road


def test_beyond_both_ends_the_line_goes_on_straight():
    f = RouteFrame(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]))
    w = f.to_world(np.array([[-30.0, 1.0], [99.0, 150.0]]))
    np.testing.assert_allclose(w, [[-30.0, 1.0], [250.0, 1.0]], atol=1e-9)
    assert f.to_world(np.array([[-EXTENSION_M - 500.0, 0.0]]))[0, 0] == -EXTENSION_M  # held at its far end


@pytest.mark.parametrize("x,y", [(20.0, 1.0), (150.0, -2.0), (260.0, 3.0)])
def test_to_network_inverts_to_world_on_a_bent_line(x, y):
    f = RouteFrame(np.array([[0.0, 0.0], [100.0, 0.0], [200.0, 50.0], [300.0, 50.0]]), y_offset_m=0.5)
    X, Y = f.to_network(x, y)
    np.testing.assert_allclose(f.to_world(np.array([[X, Y]]))[0], [x, y], atol=1e-9)


def test_direction_follows_the_segments():
    f = RouteFrame(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]))
    assert f.direction_at(50.0) == 0.0
    assert f.direction_at(150.0) == pytest.approx(math.pi / 2)


def test_offset_polyline_moves_each_vertex_along_its_normal():
    p = offset_polyline(np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]), 2.0)
    np.testing.assert_allclose(p, [[0.0, 2.0], [10.0, 2.0], [20.0, 2.0]])
    q = offset_polyline(np.array([[0.0, 0.0], [0.0, 10.0]]), -1.0)  # northbound, 1 m to its right: east
    np.testing.assert_allclose(q, [[1.0, 0.0], [1.0, 10.0]])
