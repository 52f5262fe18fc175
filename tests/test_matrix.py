"""The accuracy matrix (`epgsim bench accuracy`, `epgsim.predict.matrix`) on a tiny data set: the
rows and columns it promises, each row against CV, and the markdown table."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from epgsim.predict.matrix import judging_files

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "data"
TINY = {"name": "tiny_free", "backend": "sumo", "duration_s": 16,
        "road": {"type": "straight", "lanes": 3, "length_m": 600},
        "traffic": {"preset": "moderate", "warmup_s": 15}, "ego": {"lane": 1, "start_x_m": 250},
        "generation": {"other_egos_radius_m": 0}}


def test_the_judging_half_is_every_second_distinct_file(tmp_path):
    for i, name in enumerate("abcde"):
        (tmp_path / f"{name}.csv").write_text(f"file {i}")
    (tmp_path / "f.csv").write_text("file 0")  # a copy of a.csv: left out
    assert [p.name for p in judging_files(tmp_path)] == ["b.csv", "d.csv"]


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED / "sumo_us101_scenes").is_dir(), reason="the shared data are not present")
def test_the_matrix_has_the_rows_and_columns_it_promises(tmp_path):
    sc = tmp_path / "tiny.yaml"
    sc.write_text(yaml.safe_dump(TINY))
    ngsim = tmp_path / "ngsim"
    ngsim.mkdir()
    for f in sorted((SHARED / "ngsim_us101_dev").glob("*.csv"))[:6]:  # some are copies of others
        shutil.copy(f, ngsim / f.name)
    scenes = tmp_path / "scenes"
    shutil.copytree(SHARED / "sumo_us101_scenes" / "USA_US101-5_1_I-1-1", scenes / "USA_US101-5_1_I-1-1")
    out, md = tmp_path / "m.json", tmp_path / "m.md"
    done = subprocess.run([sys.executable, "-m", "epgsim.cli", "bench", "accuracy", "--scenarios", str(sc),
                           "--ngsim", str(ngsim), "--scenes", str(scenes), "--episodes", "1", "--workers", "1",
                           "--checkpoint", "epg_mgcn=default", "--checkpoint", "again=default",
                           "--data-dir", str(tmp_path / "data"), "--json", str(out), "--markdown", str(md)],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    m = json.loads(out.read_text())
    assert m["rows"] == ["cv", "epg_mgcn", "again"]
    assert m["column_order"] == ["tiny_free", "ngsim_judging", "us101_scenes"]
    assert sorted(m["columns"]) == sorted(m["column_order"])
    for col in m["columns"].values():
        assert col["windows"] > 0 and set(col["models"]) == {"cv", "epg_mgcn", "again"}
        assert col["models"]["cv"]["ade_vs_cv"] == 1.0
        a, b = col["models"]["epg_mgcn"], col["models"]["again"]
        assert a["ade"] == b["ade"] and a["ade_vs_cv"] == pytest.approx(a["ade"] / col["models"]["cv"]["ade"])
        assert set(a["rmse_s"]) == {"1", "2", "3", "4", "5"} and a["per_category"]
    text = md.read_text()
    assert "| predictor | tiny_free | ngsim_judging | us101_scenes |" in text
    assert "| cv | 1.00 / 1.00 | 1.00 / 1.00 | 1.00 / 1.00 |" in text
