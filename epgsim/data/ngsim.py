"""NGSIM trajectory CSV <-> `Tracks`.

The CSV layout is that of the public NGSIM trajectory files (US-101, I-80), 18 columns in this
order (`NGSIM_COLUMNS`); units feet, ft/s, ft/s^2, Global_Time in ms, Time_Headway in s:

    Vehicle_ID, Frame_ID, Total_Frames, Global_Time, Local_X, Local_Y, Global_X, Global_Y,
    v_length, v_Width, v_Class, v_Vel, v_Acc, Lane_ID, Preceding, Following,
    Space_Headway, Time_Headway

Mapping to the world frame of `epgsim.sim.base` (x along the road, y to the LEFT, 0 at the right
edge of the mainline, centre-of-footprint positions, lane 0 = leftmost):

- ``Local_Y`` = longitudinal position of the FRONT bumper centre = ``x + length/2 * cos(heading)``;
- ``Local_X`` = lateral position of the front bumper centre from the LEFT edge of the mainline,
  growing to the right = ``road_width - (y + length/2 * sin(heading))``;
- ``Global_X``, ``Global_Y`` (written by `write_ngsim_csv`) = the world-frame x and y of the
  front bumper centre, in feet, unrotated (so Global_Y grows to the LEFT, unlike Local_X).
  The reader ignores both: real files put a surveyed coordinate system there;
- ``Lane_ID`` = ``lane + 1`` (1 = leftmost); ``Lane_ID`` 0 stands for lane -1 (off the lanes);
- ``v_Class``: 1 motorcycle, 2 car, 3 truck (`Category.ngsim_class`).

One file is one scene; Vehicle_ID is unique within a file only.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from epgsim.atomic import write_text
from epgsim.core import STEP_S, Category
from epgsim.data.tracks import Tracks

#: metres per foot (exact)
FT = 0.3048
#: NGSIM lane width: 12 ft
NGSIM_LANE_WIDTH_M = 12.0 * FT
#: Time_Headway written for a stopped (or nearly stopped) follower, as NGSIM does
STOPPED_TIME_HEADWAY_S = 9999.99

NGSIM_COLUMNS = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y", "Global_X",
    "Global_Y", "v_length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID", "Preceding",
    "Following", "Space_Headway", "Time_Headway",
)  # fmt: skip

#: the columns `read_ngsim_csv` needs (others may be missing; extra columns are ignored)
REQUIRED_COLUMNS = (
    "Vehicle_ID", "Global_Time", "Local_X", "Local_Y", "v_length", "v_Width", "v_Class", "v_Vel",
    "Lane_ID",
)  # fmt: skip

_INTEGER_COLUMNS = ("Vehicle_ID", "v_Class", "Lane_ID")
#: the values a column may hold (feet, ft/s, ms): far beyond any real recording, yet bounded, so
#: that an id does not wrap in its integer type and a coordinate stays a float32 number
_RANGES = {"Vehicle_ID": (0, 2**53), "Lane_ID": (0, 1000), "Global_Time": (0, 1e15), "Local_X": (-1e6, 1e6),
           "Local_Y": (-1e7, 1e7), "v_length": (0, 1000), "v_Width": (0, 100), "v_Vel": (-1000, 1000)}


class NgsimFormatError(ValueError):
    """An NGSIM CSV file that cannot be read; the message names the file, line and column."""


# --------------------------------------------------------------------------------------------
# writing


def write_ngsim_csv(tracks: Tracks, path: str | os.PathLike, road_width_m: float, n_lanes: int,
                    lane_width_m: float) -> Path:
    """Write ``tracks`` as an NGSIM trajectory CSV at ``path`` (atomically); returns the path.

    ``road_width_m`` is the width of the mainline (its left edge is Local_X = 0) and must equal
    ``n_lanes * lane_width_m`` (the world frame puts the mainline at ``0 <= y <= n_lanes *
    lane_width_m``; a mismatch would make the file disagree with `read_ngsim_csv`); lanes must be
    in ``-1 .. n_lanes`` (``n_lanes`` = the on-ramp / acceleration lane).

    Per row: Frame_ID = 1-based frame index of ``tracks``; Global_Time = ``round(t * 1000)`` ms;
    Total_Frames = the vehicle's number of valid frames; v_Vel = |velocity|; v_Acc = backward
    difference of speed over the time since the vehicle's previous row (0 on its first row);
    Preceding / Following = Vehicle_ID of the nearest vehicle ahead / behind in the same lane
    at that frame by front-bumper x (ties broken by id; 0 if none, and always 0 for lane -1);
    Space_Headway = front-to-front x distance to the Preceding vehicle [ft] (0 if none);
    Time_Headway = Space_Headway / v_Vel [s], 0 if there is no Preceding vehicle and
    `STOPPED_TIME_HEADWAY_S` (9999.99, as in NGSIM and the US-101 excerpts) if the vehicle is
    stopped (or the quotient exceeds it). Every float has 3 decimals; rows are sorted by
    Vehicle_ID then Frame_ID.
    """
    path = Path(path)
    if n_lanes < 1 or lane_width_m <= 0:
        raise ValueError(f"need n_lanes >= 1 and lane_width_m > 0, got {n_lanes}, {lane_width_m}")
    if abs(road_width_m - n_lanes * lane_width_m) > 1e-6:
        raise ValueError(
            f"road_width_m={road_width_m} is not n_lanes * lane_width_m = {n_lanes * lane_width_m}"
        )
    valid = np.asarray(tracks.valid, bool)
    lane = np.asarray(tracks.lane)
    if np.any(valid & ((lane < -1) | (lane > n_lanes))):
        raise ValueError(f"lanes outside -1..{n_lanes} in tracks")
    T, V = valid.shape

    length = tracks.size[:, 0]
    half = length[None, :] / 2.0
    front_x = tracks.xy[:, :, 0] + half * np.cos(tracks.heading)
    front_y = tracks.xy[:, :, 1] + half * np.sin(tracks.heading)
    speed = np.hypot(tracks.velocity[:, :, 0], tracks.velocity[:, :, 1])
    ids = np.asarray(tracks.ids, np.int64)

    preceding, following, space = _headways(front_x, lane, valid, ids)
    with np.errstate(divide="ignore", invalid="ignore"):
        time_hw = np.where(speed > 1e-6, space / np.maximum(speed, 1e-12), np.inf)
    time_hw = np.where(preceding > 0, np.minimum(time_hw, STOPPED_TIME_HEADWAY_S), 0.0)
    global_ms = np.rint(np.asarray(tracks.t, float) * 1000.0).astype(np.int64)

    lines = [",".join(NGSIM_COLUMNS)]
    for v in range(V):
        frames = np.flatnonzero(valid[:, v])
        if frames.size == 0:
            continue
        sp = speed[frames, v]
        acc = np.zeros(frames.size)
        if frames.size > 1:
            acc[1:] = np.diff(sp) / np.diff(np.asarray(tracks.t, float)[frames])
        cols = {
            "Local_X": (road_width_m - front_y[frames, v]) / FT,
            "Local_Y": front_x[frames, v] / FT,
            "Global_X": front_x[frames, v] / FT,
            "Global_Y": front_y[frames, v] / FT,
            "v_Vel": sp / FT,
            "v_Acc": acc / FT,
            "Space_Headway": space[frames, v] / FT,
            "Time_Headway": time_hw[frames, v],
        }
        cols = {k: _fmt3(a) for k, a in cols.items()}
        vid = int(ids[v])
        v_len, v_wid = _fmt3(np.array([tracks.size[v, 0] / FT, tracks.size[v, 1] / FT]))
        v_class = Category(int(tracks.category[v])).ngsim_class
        total = frames.size
        for i, f in enumerate(frames):
            lines.append(
                f"{vid},{f + 1},{total},{global_ms[f]},{cols['Local_X'][i]},{cols['Local_Y'][i]},"
                f"{cols['Global_X'][i]},{cols['Global_Y'][i]},{v_len},{v_wid},{v_class},"
                f"{cols['v_Vel'][i]},{cols['v_Acc'][i]},{int(lane[f, v]) + 1},"
                f"{preceding[f, v]},{following[f, v]},{cols['Space_Headway'][i]},"
                f"{cols['Time_Headway'][i]}"
            )
    write_text(path, "\n".join(lines) + "\n")
    return path


def _fmt3(a: np.ndarray) -> list[str]:
    """Fixed 3 decimals, never "-0.000"."""
    a = np.round(np.asarray(a, float), 3) + 0.0
    return [f"{x:.3f}" for x in a]


def _headways(front_x: np.ndarray, lane: np.ndarray, valid: np.ndarray, ids: np.ndarray):
    """Preceding / Following ids (T, V) int64 and front-to-front gap [m] (T, V) per frame."""
    T, V = valid.shape
    preceding = np.zeros((T, V), np.int64)
    following = np.zeros((T, V), np.int64)
    space = np.zeros((T, V))
    for f in range(T):
        cols = np.flatnonzero(valid[f] & (lane[f] >= 0))
        if cols.size < 2:
            continue
        order = cols[np.lexsort((ids[cols], front_x[f, cols], lane[f, cols]))]
        same = lane[f, order[1:]] == lane[f, order[:-1]]
        behind, ahead = order[:-1][same], order[1:][same]
        preceding[f, behind] = ids[ahead]
        following[f, ahead] = ids[behind]
        space[f, behind] = front_x[f, ahead] - front_x[f, behind]
    return preceding, following, space


# --------------------------------------------------------------------------------------------
# reading


def iter_ngsim_files(path: str | os.PathLike) -> Iterator[Path]:
    """``path`` itself if it is a file, else the ``*.csv`` files of the directory (sorted, not
    recursive). Raises FileNotFoundError if ``path`` does not exist."""
    p = Path(path)
    if p.is_file():
        yield p
    elif p.is_dir():
        yield from sorted(q for q in p.glob("*.csv") if q.is_file())
    else:
        raise FileNotFoundError(f"no NGSIM file or directory at {p}")


def read_ngsim_csv(path_or_paths: str | os.PathLike | Iterable[str | os.PathLike],
                   target_dt_s: float | None = STEP_S, n_lanes: int | None = None,
                   lane_width_m: float = NGSIM_LANE_WIDTH_M, **kwargs) -> list[Tracks]:
    """Read NGSIM CSV files into one `Tracks` per file (a file is one scene).

    ``path_or_paths``: a file, a directory (its ``*.csv``, see `iter_ngsim_files`) or an
    iterable of those; the result follows that order. Other keywords go to `read_ngsim_file`.
    """
    if isinstance(path_or_paths, (str, os.PathLike)):
        sources = [path_or_paths]
    else:
        sources = list(path_or_paths)
    out = []
    for src in sources:
        for f in iter_ngsim_files(src):
            out.append(read_ngsim_file(f, target_dt_s=target_dt_s, n_lanes=n_lanes,
                                       lane_width_m=lane_width_m, **kwargs))
    return out


def read_ngsim_file(path: str | os.PathLike, target_dt_s: float | None = STEP_S,
                    n_lanes: int | None = None, lane_width_m: float = NGSIM_LANE_WIDTH_M,
                    heading_window_s: float = 0.4, min_heading_speed_mps: float = 1.0) -> Tracks:
    """One NGSIM CSV file -> `Tracks` in the world frame (metres, centres), ``ego_id = -1``.

    - Time: the source period is the median difference of the file's distinct Global_Time
      values; rows are put on that grid counted from the file's first Global_Time, and every
      ``k``-th grid frame is kept, ``k = target_dt_s / period`` (an integer, else
      NgsimFormatError), so all vehicles of a file share one phase (the first frame).
      ``t = Global_Time / 1000`` [s] (absolute, not shifted to 0). ``target_dt_s=None`` keeps
      the source period. A repeated (Vehicle_ID, time) keeps its first row.
    - Lateral: ``y_front = n_lanes * lane_width_m - Local_X``, with ``n_lanes`` = the file's
      largest Lane_ID unless given (pass it when the file has ramp lanes beyond the mainline,
      e.g. files written by `write_ngsim_csv` with vehicles on the acceleration lane, or the
      original US-101 with Lane_ID 6-8) and 12 ft lanes unless given.
    - Heading: direction of the front bumper's displacement over +/- ``heading_window_s``
      (clipped at the ends of each contiguous run of frames, at the target rate); 0 (along the
      road) where that displacement is slower than ``min_heading_speed_mps`` or the vehicle has
      a single frame.
    - Centre = front - length/2 * (cos, sin)(heading).
    - Velocity = v_Vel along the heading (keeps the recorded speed; positions are not
      differentiated, so noisy NGSIM positions do not inflate speeds).
    - Category from v_Class (1, 2, 3; anything else is an error); size (length, width) and
      category from the vehicle's first kept row; lane = Lane_ID - 1.
    """
    path = Path(path)
    data, line_no = _parse(path)
    n = data["Vehicle_ID"].size
    if n == 0:
        raise NgsimFormatError(f"{path}: no data rows")

    bad_class = ~np.isin(data["v_Class"], (1, 2, 3))
    if bad_class.any():
        r = int(np.flatnonzero(bad_class)[0])
        raise NgsimFormatError(
            f"{path}: line {line_no[r]}, column v_Class: {data['v_Class'][r]:g} is not "
            f"1 (motorcycle), 2 (car) or 3 (truck)"
        )
    _check_units(path, data, line_no)
    gt = data["Global_Time"]
    times = np.unique(gt)
    _check_time_gaps(path, data, line_no, times)
    period_ms = float(np.median(np.diff(times))) if times.size > 1 else None
    if period_ms is None:
        period_ms = 1000.0 * (target_dt_s if target_dt_s is not None else 0.1)
    if period_ms <= 0:
        raise NgsimFormatError(f"{path}: column Global_Time: cannot infer the sampling period")
    if target_dt_s is None:
        k, dt_s = 1, period_ms / 1000.0
    else:
        ratio = target_dt_s * 1000.0 / period_ms
        k = int(round(ratio))
        if k < 1 or abs(ratio - k) > 0.01 * max(k, 1):
            raise NgsimFormatError(
                f"{path}: column Global_Time: source period {period_ms / 1000.0:g} s cannot be "
                f"resampled to {target_dt_s:g} s by an integer factor"
            )
        dt_s = float(target_dt_s)
    gt0 = float(times[0])
    grid = (gt - gt0) / period_ms
    j = np.rint(grid).astype(np.int64)
    off = np.abs(grid - j) > 0.25
    if np.any(off):
        r = int(np.flatnonzero(off)[0])
        raise NgsimFormatError(
            f"{path}: line {line_no[r]}, column Global_Time: {gt[r]:g} ms is off the "
            f"{period_ms:g} ms grid"
        )

    if n_lanes is None:
        n_lanes = max(1, int(data["Lane_ID"].max()))
    road_width_m = n_lanes * lane_width_m

    keep = np.flatnonzero(j % k == 0)
    frame = j[keep] // k
    vid = data["Vehicle_ID"][keep].astype(np.int64)
    # stable order by (vehicle, frame) so the first row of a duplicate wins
    order = np.lexsort((np.arange(keep.size), frame, vid))
    keep, frame, vid = keep[order], frame[order], vid[order]
    first = np.ones(keep.size, bool)
    first[1:] = (vid[1:] != vid[:-1]) | (frame[1:] != frame[:-1])
    keep, frame, vid = keep[first], frame[first], vid[first]

    ids, col = np.unique(vid, return_inverse=True)
    T = int(frame.max()) + 1
    V = ids.size
    if T * V > MAX_TRACK_CELLS:
        raise NgsimFormatError(f"{path}: {T:,} frames x {V:,} vehicles is beyond the {MAX_TRACK_CELLS:,} (frame, "
                               f"vehicle) cells epgsim holds per file: split the file by time")
    valid = np.zeros((T, V), bool)
    valid[frame, col] = True
    fx = np.zeros((T, V))
    fy = np.zeros((T, V))
    spd = np.zeros((T, V))
    lane = np.full((T, V), -1, np.int16)
    fx[frame, col] = data["Local_Y"][keep] * FT
    fy[frame, col] = road_width_m - data["Local_X"][keep] * FT
    spd[frame, col] = data["v_Vel"][keep] * FT
    lane[frame, col] = (data["Lane_ID"][keep] - 1).astype(np.int16)

    first_row = np.zeros(V, np.int64)
    starts = np.flatnonzero(np.r_[True, vid[1:] != vid[:-1]])  # first kept row per vehicle
    first_row[col[starts]] = keep[starts]
    size = np.stack([data["v_length"][first_row], data["v_Width"][first_row]], axis=1) * FT
    category = np.array([Category.from_ngsim_class(int(c)) for c in data["v_Class"][first_row]],
                        np.int8)

    heading = _headings(fx, fy, valid, dt_s, heading_window_s, min_heading_speed_mps)
    half = size[None, :, 0] / 2.0
    cos, sin = np.cos(heading), np.sin(heading)
    xy = np.stack([fx - half * cos, fy - half * sin], axis=-1)
    velocity = np.stack([spd * cos, spd * sin], axis=-1)
    xy[~valid] = 0.0
    velocity[~valid] = 0.0
    t = gt0 / 1000.0 + np.arange(T) * dt_s
    return Tracks(t=t, ids=ids.astype(np.int64), category=category, size=size, xy=xy,
                  velocity=velocity, heading=heading, lane=lane, valid=valid, dt_s=dt_s, ego_id=-1)


#: the most (frame, vehicle) cells one file may span (its tracks are dense arrays of that size)
MAX_TRACK_CELLS = 50_000_000
#: the longest pause [s] between two consecutive Global_Time values of a file
MAX_TIME_GAP_S = 60.0
#: NGSIM lengths are in feet: a car is about 15 ft; a median vehicle below this [ft] is a file in metres
MIN_MEDIAN_LENGTH_FT = 8.0


def _check_units(path: Path, data: dict[str, np.ndarray], line_no: list[int]) -> None:
    """NGSIM CSV is in feet: a file whose median vehicle is shorter than 8 ft (a car is about 15
    ft, 4.6 m) is a file in metres, which would read as vehicles a third of their size."""
    length = data["v_length"]
    if length.size and float(np.median(length)) < MIN_MEDIAN_LENGTH_FT:
        raise NgsimFormatError(f"{path}: column v_length: the median vehicle is {float(np.median(length)):g} long; "
                               f"NGSIM CSV is in feet (a car is about 15 ft): is the file in metres?")


def _check_time_gaps(path: Path, data: dict[str, np.ndarray], line_no: list[int], times: np.ndarray) -> None:
    """A pause of more than `MAX_TIME_GAP_S` between consecutive Global_Time values is a value
    off (one wrong timestamp would otherwise span years of frames)."""
    if times.size < 2:
        return
    gaps = np.diff(times)
    k = int(np.argmax(gaps))
    if gaps[k] > 1000.0 * MAX_TIME_GAP_S:
        after = float(times[k + 1])
        r = int(np.flatnonzero(data["Global_Time"] == after)[0])
        raise NgsimFormatError(f"{path}: line {line_no[r]}, column Global_Time: {after:g} ms is {gaps[k] / 1000.0:g} s "
                               f"after the time before it (at most {MAX_TIME_GAP_S:g} s): a value off?")


def _parse(path: Path) -> tuple[dict[str, np.ndarray], list[int]]:
    """The required columns as float arrays, and the file line number of each row."""
    try:
        fh = open(path, newline="", encoding="utf-8", errors="strict")
    except OSError as e:
        raise NgsimFormatError(f"{path}: cannot open: {e}") from None
    try:
        with fh:
            return _parse_rows(path, csv.reader(fh))
    except UnicodeDecodeError as e:
        raise NgsimFormatError(f"{path}: not UTF-8 text (byte {e.start} of a block): not an NGSIM CSV file") from None
    except csv.Error as e:
        raise NgsimFormatError(f"{path}: not CSV: {e}") from None


def _parse_rows(path: Path, reader) -> tuple[dict[str, np.ndarray], list[int]]:
    header = next(reader, None)
    if header is None:
        raise NgsimFormatError(f"{path}: empty file (no header line)")
    header = [h.strip().lstrip("\ufeff") for h in header]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise NgsimFormatError(f"{path}: missing column(s) {', '.join(missing)}")
    index = {c: header.index(c) for c in REQUIRED_COLUMNS}
    need = max(index.values()) + 1
    rows: list[list[str]] = []
    line_no: list[int] = []
    for row in reader:
        if not row or all(not f.strip() for f in row):
            continue
        if len(row) < need:
            raise NgsimFormatError(
                f"{path}: line {reader.line_num}: {len(row)} fields, header has {len(header)}"
            )
        rows.append(row)
        line_no.append(reader.line_num)
    data = {}
    for c, i in index.items():
        strings = [r[i] for r in rows]
        try:
            a = np.asarray(strings, dtype=np.float64) if strings else np.zeros(0)
            bad = ~np.isfinite(a)
            if c in _INTEGER_COLUMNS:
                bad |= a != np.round(a)
        except ValueError:
            a, bad = None, None
        if a is None or bad.any():
            for r, s in enumerate(strings):
                try:
                    x = float(s)
                    ok = math.isfinite(x) and (c not in _INTEGER_COLUMNS or x == round(x))
                except ValueError:
                    ok = False
                if not ok:
                    kind = "an integer" if c in _INTEGER_COLUMNS else "a finite number"
                    raise NgsimFormatError(
                        f"{path}: line {line_no[r]}, column {c}: {s!r} is not {kind}"
                    )
        lo, hi = _RANGES.get(c, (-math.inf, math.inf))
        out = (a < lo) | (a > hi)
        if out.any():
            r = int(np.flatnonzero(out)[0])
            raise NgsimFormatError(f"{path}: line {line_no[r]}, column {c}: {strings[r]!r} is outside [{lo:g}, {hi:g}]")
        data[c] = a
    return data, line_no


def _headings(fx: np.ndarray, fy: np.ndarray, valid: np.ndarray, dt_s: float, window_s: float,
              min_speed_mps: float) -> np.ndarray:
    """(T, V) heading [rad] from the smoothed displacement of (fx, fy); 0 where too slow."""
    T, V = valid.shape
    heading = np.zeros((T, V))
    k = max(1, int(round(window_s / dt_s)))
    for v in range(V):
        frames = np.flatnonzero(valid[:, v])
        if frames.size < 2:
            continue
        for run in np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1):
            m = run.size
            if m < 2:
                continue
            i = np.arange(m)
            lo, hi = run[np.maximum(i - k, 0)], run[np.minimum(i + k, m - 1)]
            dx = fx[hi, v] - fx[lo, v]
            dy = fy[hi, v] - fy[lo, v]
            moving = np.hypot(dx, dy) >= min_speed_mps * (hi - lo) * dt_s
            heading[run[moving], v] = np.arctan2(dy[moving], dx[moving])
    return heading
