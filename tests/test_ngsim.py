import csv
import math
from pathlib import Path

import numpy as np
import pytest

from epgsim.data.ngsim import (
    FT,
    NGSIM_COLUMNS,
    NgsimFormatError,
    iter_ngsim_files,
    read_ngsim_csv,
    read_ngsim_file,
    write_ngsim_csv,
)
from epgsim.data.tracks import Tracks
from epgsim.sim.base import Category

REAL_DIR = Path("/work/shared/data/ngsim_us101_dev")


def _row(vid, j, local_x, local_y, length, width, v_class, vel, lane_id):
    """One NGSIM row at 10 Hz frame j (Global_Time 1000 + 100 j)."""
    return [vid, j + 1, 10, 1000 + 100 * j, local_x, local_y, 0.0, 0.0, length, width, v_class,
            vel, 0.0, lane_id, 0, 0, 0.0, 0.0]


def _write_rows(path, rows, header=NGSIM_COLUMNS):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


@pytest.fixture
def small_csv(tmp_path):
    rows = []
    # id 12: car, lane 1, 6 ft from the left edge, 5 ft per frame (50 ft/s), frames 0..9
    rows += [_row(12, j, 6.0, 100 + 5 * j, 15.0, 6.0, 2, 50.0, 1) for j in range(10)]
    # id 3: truck, lane 2, appears at frame 1 (odd phase), 4 ft per frame
    rows += [_row(3, j, 18.0, 40 + 4 * j, 40.0, 8.5, 3, 40.0, 2) for j in range(1, 10)]
    # id 7: motorcycle, lane 3, stopped, frames 0..5
    rows += [_row(7, j, 30.0, 200.0, 7.0, 3.0, 1, 0.0, 3) for j in range(6)]
    # id 5: car moving left (Local_X -1 ft/frame) and ahead (+3 ft/frame), frames 0..5
    rows += [_row(5, j, 20.0 - j, 300 + 3 * j, 15.0, 6.0, 2, math.sqrt(10) * 10, 2) for j in range(6)]
    rows = rows[::-1]  # row order must not matter
    return _write_rows(tmp_path / "small.csv", rows)


def test_import_hand_written_10hz(small_csv):
    (tr,) = read_ngsim_csv(small_csv)
    assert tr.ego_id == -1
    assert tr.dt_s == 0.2
    # 10 Hz frames 0..9 -> frames 0, 2, 4, 6, 8 kept (common phase from the file's first time)
    np.testing.assert_allclose(tr.t, [1.0, 1.2, 1.4, 1.6, 1.8])
    assert tr.ids.tolist() == [3, 5, 7, 12]
    assert tr.category.tolist() == [Category.TRUCK, Category.CAR, Category.MOTORCYCLE, Category.CAR]
    np.testing.assert_allclose(tr.size, np.array([[40, 8.5], [15, 6], [7, 3], [15, 6]]) * FT)
    c3, c5, c7, c12 = range(4)
    assert tr.valid[:, c3].tolist() == [False, True, True, True, True]
    assert tr.valid[:, c5].tolist() == [True, True, True, False, False]
    assert tr.valid[:, c7].tolist() == [True, True, True, False, False]
    assert tr.valid[:, c12].all()
    # road width inferred from Lane_ID max 3: 3 * 12 ft = 10.9728 m
    j = np.array([0, 2, 4, 6, 8])
    np.testing.assert_allclose(tr.xy[:, c12, 0], (100 + 5 * j - 7.5) * FT)  # front -> centre
    np.testing.assert_allclose(tr.xy[:, c12, 1], 9.144)  # 36 ft - 6 ft = 30 ft
    np.testing.assert_allclose(tr.xy[1:, c3, 0], (40 + 4 * j[1:] - 20) * FT)
    np.testing.assert_allclose(tr.xy[1:, c3, 1], 5.4864)
    np.testing.assert_allclose(tr.xy[:3, c7], [[196.5 * FT, 1.8288]] * 3)
    assert tr.xy[0, c3].tolist() == [0.0, 0.0]
    # speeds from v_Vel along the heading
    np.testing.assert_allclose(tr.velocity[:, c12], [[15.24, 0.0]] * 5, atol=1e-12)
    np.testing.assert_allclose(tr.velocity[:3, c7], 0.0)
    np.testing.assert_allclose(tr.heading[:, c12], 0.0)
    assert tr.heading[:3, c7].tolist() == [0.0, 0.0, 0.0]  # stopped: heading 0
    # diagonal mover: heading atan2(1, 3), centre = front - 7.5 ft along the heading
    h = math.atan2(1.0, 3.0)
    np.testing.assert_allclose(tr.heading[:3, c5], h)
    jj = np.array([0, 2, 4])
    front = np.stack([(300 + 3 * jj) * FT, 10.9728 - (20.0 - jj) * FT], axis=1)
    np.testing.assert_allclose(tr.xy[:3, c5], front - 7.5 * FT * np.array([math.cos(h), math.sin(h)]))
    np.testing.assert_allclose(tr.velocity[:3, c5], [[9.144, 3.048]] * 3)
    # lanes: Lane_ID - 1, -1 where invalid
    assert tr.lane[:, c12].tolist() == [0] * 5
    assert tr.lane[:, c3].tolist() == [-1, 1, 1, 1, 1]
    assert tr.lane[:, c7].tolist() == [2, 2, 2, -1, -1]


def test_import_keeps_source_rate_and_explicit_lanes(small_csv):
    tr = read_ngsim_file(small_csv, target_dt_s=None, n_lanes=4, lane_width_m=3.5)
    assert tr.n_frames == 10 and tr.dt_s == pytest.approx(0.1)
    np.testing.assert_allclose(tr.xy[:, 3, 1], 14.0 - 6 * FT)
    with pytest.raises(NgsimFormatError, match="integer factor"):
        read_ngsim_file(small_csv, target_dt_s=0.25)


def _hand_tracks():
    """3 lanes of 3.6 m (mainline 0..10.8 m) + the ramp lane 3; 6 frames at 5 Hz."""
    T, dt = 6, 0.2
    t = np.arange(T) * dt
    ids = np.array([1, 4, 9])
    xy = np.zeros((T, 3, 2))
    vel = np.zeros((T, 3, 2))
    heading = np.zeros((T, 3))
    lane = np.full((T, 3), -1, np.int16)
    valid = np.zeros((T, 3), bool)
    # id 1: car in lane 1 changing left at 0.5 m/s lateral, 20 m/s along x
    xy[:, 0] = np.stack([50 + 20 * t, 5.4 + 0.5 * t], axis=1)
    vel[:, 0] = [20.0, 0.5]
    heading[:, 0] = math.atan2(0.5, 20.0)
    lane[:, 0] = 1
    valid[:, 0] = True
    # id 4: truck ahead in lane 1, 15 m/s, from frame 2
    xy[2:, 1] = np.stack([90 + 15 * t[2:], np.full(4, 5.4)], axis=1)
    vel[2:, 1] = [15.0, 0.0]
    lane[2:, 1] = 1
    valid[2:, 1] = True
    # id 9: motorcycle on the ramp (y < 0), accelerating 10 -> 12 m/s, frames 0..3
    v9 = 10 + 2.5 * t[:4]
    xy[:4, 2] = np.stack([30 + 10 * t[:4] + 1.25 * t[:4] ** 2, np.full(4, -1.8)], axis=1)
    vel[:4, 2, 0] = v9
    lane[:4, 2] = 3
    valid[:4, 2] = True
    return Tracks(t=t, ids=ids, category=np.array([0, 1, 2], np.int8),
                  size=np.array([[4.8, 1.9], [16.0, 2.6], [2.2, 0.8]]), xy=xy, velocity=vel,
                  heading=heading, lane=lane, valid=valid, dt_s=dt, ego_id=1)


def test_write_then_read_round_trip(tmp_path):
    tr = _hand_tracks()
    path = write_ngsim_csv(tr, tmp_path / "out" / "ep.csv", road_width_m=10.8, n_lanes=3, lane_width_m=3.6)
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["ep.csv"]  # no temp file left
    back = read_ngsim_file(path, n_lanes=3, lane_width_m=3.6)
    assert back.ids.tolist() == [1, 4, 9]
    np.testing.assert_allclose(back.t, tr.t, atol=1e-9)
    assert (back.valid == tr.valid).all()
    np.testing.assert_allclose(back.xy[tr.valid], tr.xy[tr.valid], atol=1e-3)
    assert back.category.tolist() == tr.category.tolist()
    assert (back.lane == tr.lane).all()
    np.testing.assert_allclose(back.size, tr.size, atol=1e-3)
    np.testing.assert_allclose(back.heading[tr.valid], tr.heading[tr.valid], atol=1e-4)
    np.testing.assert_allclose(back.velocity[tr.valid], tr.velocity[tr.valid], atol=1e-3)


def test_written_columns_and_values(tmp_path):
    tr = _hand_tracks()
    path = write_ngsim_csv(tr, tmp_path / "ep.csv", road_width_m=10.8, n_lanes=3, lane_width_m=3.6)
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(NGSIM_COLUMNS)
    rows = list(csv.DictReader(lines))
    assert len(rows) == 6 + 4 + 4
    key = [(int(r["Vehicle_ID"]), int(r["Frame_ID"])) for r in rows]
    assert key == sorted(key) and key[0] == (1, 1) and key[6] == (4, 3)
    r = rows[0]  # id 1, frame 1: front = centre + 2.4 m along the heading
    h = math.atan2(0.5, 20.0)
    assert r["Total_Frames"] == "6" and r["Global_Time"] == "0"
    assert r["Local_Y"] == f"{(50 + 2.4 * math.cos(h)) / FT:.3f}"
    assert r["Local_X"] == f"{(10.8 - 5.4 - 2.4 * math.sin(h)) / FT:.3f}"
    assert r["Global_Y"] == f"{(5.4 + 2.4 * math.sin(h)) / FT:.3f}"
    assert r["v_length"] == "15.748" and r["v_Width"] == "6.234"
    assert r["v_Class"] == "2" and r["Lane_ID"] == "2" and r["v_Acc"] == "0.000"
    assert r["v_Vel"] == f"{math.hypot(20, 0.5) / FT:.3f}"
    # id 1 frame 3 (t = 0.4): truck 4 ahead in the same lane
    r = rows[2]
    assert (r["Frame_ID"], r["Global_Time"], r["Preceding"], r["Following"]) == ("3", "400", "4", "0")
    gap = (90 + 15 * 0.4 + 8.0) - (50 + 20 * 0.4 + 2.4 * math.cos(h))
    assert r["Space_Headway"] == f"{gap / FT:.3f}"
    assert r["Time_Headway"] == f"{gap / math.hypot(20, 0.5):.3f}"
    assert rows[1]["Preceding"] == "0" and rows[1]["Space_Headway"] == "0.000"
    r = rows[6]  # truck, first row
    assert (r["v_Class"], r["Following"], r["Preceding"], r["Time_Headway"]) == ("3", "1", "0", "0.000")
    r = rows[11]  # motorcycle on the ramp, frame 2: Lane_ID 4, v_Acc = 2.5 m/s^2
    assert (r["Vehicle_ID"], r["Frame_ID"], r["Lane_ID"], r["v_Class"]) == ("9", "2", "4", "1")
    assert r["v_Acc"] == f"{2.5 / FT:.3f}"
    assert float(r["Local_X"]) == pytest.approx((10.8 + 1.8) / FT, abs=1e-3)
    # deterministic: writing again gives the same bytes
    again = write_ngsim_csv(tr, tmp_path / "ep2.csv", road_width_m=10.8, n_lanes=3, lane_width_m=3.6)
    assert again.read_bytes() == path.read_bytes()


def test_stopped_follower_time_headway(tmp_path):
    tr = _hand_tracks()
    vel = tr.velocity.copy()
    vel[2, 0] = 0.0
    stopped = Tracks(**{**tr.__dict__, "velocity": vel})
    path = write_ngsim_csv(stopped, tmp_path / "s.csv", road_width_m=10.8, n_lanes=3, lane_width_m=3.6)
    rows = list(csv.DictReader(path.read_text().splitlines()))
    assert rows[2]["Preceding"] == "4" and rows[2]["Time_Headway"] == "9999.990"


def test_writer_rejects_inconsistent_road(tmp_path):
    with pytest.raises(ValueError, match="road_width_m"):
        write_ngsim_csv(_hand_tracks(), tmp_path / "x.csv", road_width_m=12.0, n_lanes=3, lane_width_m=3.6)
    assert not list(tmp_path.iterdir())


def test_missing_column_names_file_and_column(tmp_path):
    header = [c for c in NGSIM_COLUMNS if c != "Local_X"]
    row = _row(1, 0, 6.0, 100.0, 15.0, 6.0, 2, 50.0, 1)
    row.pop(NGSIM_COLUMNS.index("Local_X"))
    path = _write_rows(tmp_path / "nolx.csv", [row], header=header)
    with pytest.raises(NgsimFormatError) as err:
        read_ngsim_csv(path)
    assert "nolx.csv" in str(err.value) and "Local_X" in str(err.value)


def test_bad_value_names_file_line_and_column(tmp_path):
    rows = [_row(1, j, 6.0, 100.0 + j, 15.0, 6.0, 2, 50.0, 1) for j in range(4)]
    rows[2][NGSIM_COLUMNS.index("v_Vel")] = "fast"
    path = _write_rows(tmp_path / "bad.csv", rows)
    with pytest.raises(NgsimFormatError) as err:
        read_ngsim_csv(path)
    msg = str(err.value)
    assert "bad.csv" in msg and "line 4" in msg and "v_Vel" in msg and "'fast'" in msg
    rows[2][NGSIM_COLUMNS.index("v_Vel")] = "50"
    rows[1][NGSIM_COLUMNS.index("v_Class")] = "4"
    with pytest.raises(NgsimFormatError, match=r"bad2\.csv: line 2, column v_Class"):
        read_ngsim_csv(_write_rows(tmp_path / "bad2.csv", rows[1:] + rows[:1]))


def test_iter_ngsim_files(tmp_path, small_csv):
    (tmp_path / "b.csv").write_text(small_csv.read_text())
    (tmp_path / "notes.txt").write_text("x")
    assert [p.name for p in iter_ngsim_files(tmp_path)] == ["b.csv", "small.csv"]
    assert list(iter_ngsim_files(small_csv)) == [small_csv]
    assert len(read_ngsim_csv([small_csv, tmp_path])) == 3
    with pytest.raises(FileNotFoundError):
        list(iter_ngsim_files(tmp_path / "none"))


@pytest.mark.skipif(not REAL_DIR.is_dir(), reason="real NGSIM excerpts not present")
def test_real_us101_file():
    (tr,) = read_ngsim_csv(REAL_DIR / "USA_US101-10_4_T-1.csv")
    assert tr.n_frames == 41 and tr.dt_s == 0.2 and tr.ego_id == -1  # 81 frames at 10 Hz
    speed = np.hypot(tr.velocity[..., 0], tr.velocity[..., 1])[tr.valid]
    assert 5.0 < np.median(speed) < 30.0
    assert set(np.unique(tr.category)) == {Category.CAR}
    lanes = tr.lane[tr.valid]
    assert lanes.min() == 0 and lanes.max() == 6
    y = tr.xy[..., 1][tr.valid]
    assert 0.0 < y.min() and y.max() < 7 * 12 * FT
    assert np.all(np.abs(tr.heading[tr.valid]) < 0.6)


def test_binary_and_nul_files_are_one_message(tmp_path):
    f = tmp_path / "b.csv"
    f.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(NgsimFormatError, match=r"b.csv: not UTF-8 text .*not an NGSIM CSV file"):
        read_ngsim_file(f)
    rows = [_row(1, j, 6.0, 100.0 + 5 * j, 15.0, 6.0, 2, 50.0, 1) for j in range(3)]
    rows[1][5] = "10\x005"
    with pytest.raises(NgsimFormatError, match=r"b.csv: line 3, column Local_Y: .* is not a finite number"):
        read_ngsim_file(_write_rows(f, rows))


def test_one_timestamp_far_off_is_named_not_allocated(tmp_path):
    rows = [_row(1, j, 6.0, 100.0 + 5 * j, 15.0, 6.0, 2, 50.0, 1) for j in range(10)]
    rows[7][3] = 2e11  # Global_Time of frame 7, six years later
    f = _write_rows(tmp_path / "t.csv", rows)
    with pytest.raises(NgsimFormatError, match=r"t.csv: line 9, column Global_Time: 2e\+11 ms is .* s after the time "
                                               r"before it \(at most 60 s\): a value off\?"):
        read_ngsim_file(f)


def test_a_file_in_metres_is_refused(tmp_path):
    rows = [_row(v, j, 2.0, 30.0 + 1.5 * j + 10 * v, 4.6, 1.9, 2, 15.0, 1) for v in range(3) for j in range(10)]
    with pytest.raises(NgsimFormatError, match=r"column v_length: the median vehicle is 4.6 long; NGSIM CSV is in feet"):
        read_ngsim_file(_write_rows(tmp_path / "m.csv", rows))
