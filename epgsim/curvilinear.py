"""A curvilinear road frame: the world frame of a road that is not a straight line.

A road of a user's SUMO network bends; epgsim's world frame (`epgsim.core`) is straight: x along
the road [m], y across it [m], lanes numbered from the left. `RouteFrame` maps between the two
along a reference line (a polyline in the network's coordinates): a point's x is the arc length
of its nearest point on the line, its y the signed distance to the left of the line plus
``y_offset_m``. On a straight reference along the network's x axis the map is a translation.

The reference line is extended straight beyond both ends (`EXTENSION_M`), so vehicles a little
before the road's start or past its end still have coordinates (x < 0, x > `length_m`).
Headings: world heading = network heading - the reference's direction at the nearest point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the reference line goes on straight this far [m] before its first and after its last point
EXTENSION_M = 2000.0


@dataclass(frozen=True)
class RouteFrame:
    """A reference line (m, 2) [m] in network coordinates, with arc length 0 at its first
    point; world y of the line itself: ``y_offset_m`` (left of it: larger y)."""

    points: np.ndarray
    y_offset_m: float = 0.0

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=float)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-6])
        p = p[keep]
        if len(p) < 2:
            raise ValueError("a reference line needs two distinct points")
        first, last = p[1] - p[0], p[-1] - p[-2]
        ext = np.vstack([p[0] - EXTENSION_M * first / np.linalg.norm(first), p,
                         p[-1] + EXTENSION_M * last / np.linalg.norm(last)])
        seg = np.diff(ext, axis=0)
        seg_len = np.linalg.norm(seg, axis=1)
        s0 = np.concatenate([[-EXTENSION_M], -EXTENSION_M + np.cumsum(seg_len)[:-1]])
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "_a", ext[:-1])  # segment starts (k, 2)
        object.__setattr__(self, "_u", seg / seg_len[:, None])  # unit directions (k, 2)
        object.__setattr__(self, "_len", seg_len)
        object.__setattr__(self, "_s0", s0)  # arc length at each segment's start [m]

    @property
    def length_m(self) -> float:
        """Arc length of the reference line from its first to its last point [m]."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    def _nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For points (n, 2): the nearest segment (n,), the distance along it (n,) [m] and the
        signed distance to its left (n,) [m]."""
        rel = xy[:, None, :] - self._a[None, :, :]  # (n, k, 2)
        along = np.einsum("nkd,kd->nk", rel, self._u)
        t = np.clip(along, 0.0, self._len[None, :])
        foot = self._a[None] + t[..., None] * self._u[None]
        d2 = ((xy[:, None, :] - foot) ** 2).sum(-1)
        j = np.argmin(d2, axis=1)
        rows = np.arange(len(xy))
        u = self._u[j]
        r = rel[rows, j]
        left = u[:, 0] * r[:, 1] - u[:, 1] * r[:, 0]
        return j, t[rows, j], left

    def to_world(self, xy: np.ndarray) -> np.ndarray:
        """Network coordinates (n, 2) [m] -> world frame (n, 2) [m]."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not len(xy):
            return np.zeros((0, 2))
        j, t, left = self._nearest(xy)
        return np.stack([self._s0[j] + t, left + self.y_offset_m], axis=1)

    def to_world_pose(self, xy: np.ndarray, heading_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (n, 2) [m] and headings (n,) [rad, counter-clockwise from the network's x
        axis] -> world positions (n, 2) and world headings (n,) in (-pi, pi]."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not len(xy):
            return np.zeros((0, 2)), np.zeros(0)
        j, t, left = self._nearest(xy)
        u = self._u[j]
        h = np.asarray(heading_rad, dtype=float) - np.arctan2(u[:, 1], u[:, 0])
        h = np.angle(np.exp(1j * h))
        return np.stack([self._s0[j] + t, left + self.y_offset_m], axis=1), h

    def direction_at(self, x_m: float) -> float:
        """The reference line's direction [rad, from the network's x axis] at arc length x."""
        j = int(np.clip(np.searchsorted(self._s0, x_m, side="right") - 1, 0, len(self._s0) - 1))
        return float(np.arctan2(self._u[j, 1], self._u[j, 0]))

    def to_network(self, x_m: float, y_m: float) -> tuple[float, float]:
        """World frame point -> network coordinates [m] (the offset perpendicular to the
        segment the arc length falls on)."""
        j = int(np.clip(np.searchsorted(self._s0, x_m, side="right") - 1, 0, len(self._s0) - 1))
        u = self._u[j]
        base = self._a[j] + (x_m - self._s0[j]) * u
        d = y_m - self.y_offset_m
        return float(base[0] - d * u[1]), float(base[1] + d * u[0])


def offset_polyline(points: np.ndarray, left_m: float) -> np.ndarray:
    """The polyline (m, 2) moved ``left_m`` [m] to its left (negative: right), each vertex along
    the mean of its two segments' normals."""
    p = np.asarray(points, dtype=float)
    seg = np.diff(p, axis=0)
    n = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / np.linalg.norm(seg, axis=1)[:, None]
    vn = np.vstack([n[:1], n[:-1] + n[1:], n[-1:]])
    vn /= np.linalg.norm(vn, axis=1)[:, None]
    return p + left_m * vn
