"""The shared vocabulary of epgsim: time step, horizons, vehicle categories, `Scene`, `EgoCommand`.

Everything here is plain numpy and standard library, so that every layer (simulators, data,
predictor, metrics, the closed loop) can import it without pulling any other part in. Each
constant is defined here once.

World frame (shared by every backend, by windows and by NGSIM import):

- ``x`` [m] along the main road in the direction of travel, 0 at the start of the mainline;
- ``y`` [m] across it, positive to the LEFT (a right-handed frame), 0 at the right edge of
  the rightmost mainline lane, so the mainline covers ``0 <= y <= n_lanes * lane_width``
  and an on-ramp or acceleration lane lies at ``y < 0``;
- ``heading`` [rad] counter-clockwise from +x; speeds [m/s], accelerations [m/s^2], time [s];
- positions are the CENTRE of the vehicle's footprint (SUMO reports the front bumper and
  NGSIM's Local_Y is the front bumper: converted at those boundaries);
- ``lane`` numbers lanes from the LEFT edge as NGSIM and highway-env do: 0 is the leftmost
  mainline lane, ``n_lanes - 1`` the rightmost, ``n_lanes`` the on-ramp / acceleration lane
  (NGSIM's Lane_ID is ``lane + 1``); -1 means "not on a mainline or ramp lane".
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

#: Period of one `Backend.step` [s] (5 Hz, the NGSIM sampling of the paper).
STEP_S = 0.2
#: history points of a window, including the current one (3 s at 5 Hz)
N_HISTORY = 16
#: future points of a window after the current one (5 s at 5 Hz)
N_FUTURE = 25
#: a window's neighbours: at most this far [m] ahead of or behind the ego (+/-90 ft, the paper's)
NEIGHBOUR_LONGITUDINAL_M = 27.43


class Category(enum.IntEnum):
    """Vehicle category. NGSIM v_Class: motorcycle 1, car 2, truck 3."""

    CAR = 0
    TRUCK = 1
    MOTORCYCLE = 2

    @property
    def ngsim_class(self) -> int:
        return {Category.MOTORCYCLE: 1, Category.CAR: 2, Category.TRUCK: 3}[self]

    @classmethod
    def from_ngsim_class(cls, v_class: int) -> "Category":
        return {1: cls.MOTORCYCLE, 2: cls.CAR, 3: cls.TRUCK}[int(v_class)]


CATEGORY_NAMES = tuple(c.name.lower() for c in Category)


@dataclass(frozen=True)
class Scene:
    """Every vehicle at one tick, in the world frame (module docstring).

    Shapes (N vehicles; the ego is always included and identified by ``ego_id``):
        ids (N,) int64 -- stable for the whole episode (the ego is 0)
        category (N,) int8 -- `Category`
        xy (N, 2) float64 [m] -- centre of the footprint
        velocity (N, 2) float64 [m/s]
        heading (N,) float64 [rad]
        size (N, 2) float64 [m] -- length, width
        lane (N,) int16 -- from the left, see module docstring
        collisions (C, 2) int64 -- pairs of ids that collided during the step
        teleports (P,) int64 -- ids that SUMO teleported (jam resolution) during the step
    """

    t: float
    ids: np.ndarray
    category: np.ndarray
    xy: np.ndarray
    velocity: np.ndarray
    heading: np.ndarray
    size: np.ndarray
    lane: np.ndarray
    ego_id: int = 0
    collisions: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    teleports: np.ndarray = field(default_factory=lambda: np.zeros((0,), np.int64))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def speed(self) -> np.ndarray:
        """(N,) [m/s]"""
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])

    def index_of(self, vehicle_id: int) -> int:
        hits = np.flatnonzero(self.ids == vehicle_id)
        if hits.size == 0:
            raise KeyError(f"vehicle {vehicle_id} not in scene at t={self.t:.1f}s")
        return int(hits[0])

    @property
    def ego_index(self) -> int:
        return self.index_of(self.ego_id)


@dataclass(frozen=True)
class EgoCommand:
    """What the ego does during the next `STEP_S`.

    Longitudinal: ``acceleration`` [m/s^2] if given, else track ``target_speed`` [m/s] (with
    the comfort limits), else track the ego's cruise speed (its speed when it was inserted). ``follow_leader`` additionally caps the
    acceleration with IDM towards the leader in the ego's lane, so that a "keep" ego does not
    drive into a slower leader; plans that must be played exactly as given set it False.

    Lateral: ``lane_change`` +1 starts a change one lane to the LEFT, -1 to the right, 0 keeps
    the current target lane. A change is executed (not requested): the ego moves smoothly
    (quintic profile) to the target lane centre in ``lane_change_s``, whatever the gaps are;
    a dangerous change shows up as a collision or a small gap, never as a different path.
    """

    acceleration: float | None = None
    target_speed: float | None = None
    lane_change: int = 0
    lane_change_s: float = 3.0
    follow_leader: bool = False

    def __post_init__(self) -> None:
        if self.lane_change not in (-1, 0, 1):
            raise ValueError(f"lane_change must be -1, 0 or +1, got {self.lane_change}")
        if self.lane_change_s <= 0:
            raise ValueError("lane_change_s must be > 0")


KEEP = EgoCommand(follow_leader=True)


def min_jerk(u):
    """The minimum-jerk blend s(u) = 10 u^3 - 15 u^4 + 6 u^5 on u clipped to [0, 1] (a float or
    an array): the ego's lane-change profile, and the entrants' of `epgsim.evaluate.entrants`."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
