"""``report.html`` (`epgsim report DIR`): built from a hand-made run folder, it references only
files that exist, holds its tables with the terminal's rounding, and loads in a real headless
browser (Debian's chromium) with every image."""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from epgsim.closedloop.html_report import write_report

HEAD = ["t_s", "selectors", "plan", "chosen_by", "leaves_road", "breaks_comfort", "true_score", "epg_mgcn_score",
        "cv_score", "true_collision", "true_at_fault_collision", "true_min_ttc_s", "true_min_gap_m",
        "true_max_follower_decel_mps2", "progress_m", "epg_mgcn_ade_m", "cv_ade_m"]


def _png(path: Path, w: int = 30, h: int = 20) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", (w, h), (200, 30, 30)).save(path)


def _run_dir(folder: Path) -> Path:
    """A run of two decisions: at 3 s all four selectors agree on keep; at 4 s cv's choice
    collides. Figures: what_if.png, the what-if of the 4 s decision, a timeline, an animation;
    figures.json also names a what-if that is not there."""
    summ = {"scenario": "tiny", "seed": 7, "decisions": 2, "ego_path_max_deviation_m": 0.0,
            "selectors": {"epg_mgcn": {"collisions": 0, "ttc_violations": 0, "ttc_violations_avoidable": 0,
                                       "min_gap_m": 7.654, "progress_m": 123.456, "regret": 0.5, "regret_score": 0.01234},
                          "cv": {"collisions": 1, "ttc_violations": 1, "ttc_violations_avoidable": 1,
                                 "min_gap_m": None, "progress_m": 99.0, "regret": 1.0, "regret_score": 0.5}},
            "regret_all_states": {"decisions": 2, "epg_mgcn": {"differs": 1, "regret": 0.5, "regret_score": 0.00005}},
            "counterfactual": {"epg_mgcn": {"ade": 1.234, "fde": 3.456, "plan_effect_error": 0.5, "true_plan_effect": 1.0,
                                            "plan_effect_error_behind": 0.25, "true_plan_effect_behind": 0.5,
                                            "by_plan": {"keep": {"ade": 1.0}, "brake": {
                                                "ade": 2.0, "plan_effect_error_behind": 0.3,
                                                "true_plan_effect_behind": 0.6}}}},
            "warnings": []}
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps(summ))
    rows = [["3.0", "epg_mgcn|cv|keep|oracle", "keep", "epg_mgcn|cv|keep|oracle", 0, 0, "0.9000", "0.9", "0.9", 0, 0,
             "inf", "10.000", "0", "50", "1.0", "1.1"],
            ["3.0", "epg_mgcn|cv|keep|oracle", "brake", "", 0, 0, "0.5000", "0.5", "0.5", 0, 0, "inf", "12.000", "0",
             "40", "1.0", "1.1"],
            ["4.0", "cv", "keep", "cv", 0, 0, "0.0000", "0.1", "0.9", 1, 1, "0.000", "0.000", "0", "50", "1.0", "1.1"],
            ["4.0", "cv", "brake", "", 0, 0, "0.7000", "0.5", "0.5", 0, 0, "2.500", "3.000", "0", "40", "1.0", "1.1"]]
    with (folder / "decisions.csv").open("w", newline="") as f:
        csv.writer(f).writerows([HEAD, *rows])
    for rel in ("what_if.png", "what_if/t004.0_cv.png", "safety_timeline.png", "animation.gif"):
        _png(folder / rel)
    (folder / "figures.json").write_text(json.dumps({
        "what_if.png": {"decision": "t003.0_epg_mgcn-cv-keep-oracle", "caption": "typical"},
        "what_if/t004.0_cv.png": {"decision": "t004.0_cv", "caption": "at 4 s"},
        "what_if/t009.0_cv.png": {"decision": "t009.0_cv", "caption": "gone"},
        "animation.gif": {"decision": "t004.0_cv", "caption": "the animation"}}))
    return folder


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.tables = [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            if key in a:
                self.refs.append(a[key])
        if tag == "table":
            self.tables.append(a.get("class"))


def test_report_references_only_files_that_exist_and_holds_the_tables(tmp_path):
    folder = _run_dir(tmp_path / "run")
    page = write_report(folder).read_text()
    p = _Refs()
    p.feed(page)
    assert p.refs and all((folder / r).is_file() for r in p.refs), p.refs
    assert "what_if/t009.0_cv.png" not in p.refs  # indexed but missing: not linked
    assert {"what_if.png", "what_if/t004.0_cv.png", "safety_timeline.png", "animation.gif"} <= set(p.refs)
    assert p.tables == ["scenario", "selectors", "regret", "counterfactual", "by-plan", "plans", "decisions"]
    assert not re.search(r"https?://", page) and "<script" not in page  # nothing from the network, no script
    # the terminal's rounding: gap .2f, progress .1f, regret .2f, score lost .3f; a null gap is "-"
    assert ">7.65<" in page and ">123.5<" in page and ">0.012<" in page and ">0.50<" in page
    assert re.search(r"<td>cv</td><td class=\"n\">1</td><td class=\"n\">1</td><td class=\"n\">1</td>"
                     r"<td class=\"n\">-</td>", page)
    # the per-plan share behind the ego: 0.3 / 0.6
    assert re.search(r"<td>brake</td><td class=\"n\">2.00</td><td class=\"n\">0.50</td>", page)
    # the decisions list: the 4 s decision's collision, linked to its what-if and animation
    row = next(r for r in page.split("<tr") if r.startswith(' class="bad"><td class="n">4.0<'))
    assert "keep: collision" in row and 'href="what_if/t004.0_cv.png"' in row and 'href="animation.gif"' in row


def test_report_of_a_seed_set_and_bad_folders(tmp_path):
    from epgsim.errors import UserError

    seeds = tmp_path / "seeds"
    _run_dir(seeds / "seed-1")
    write_report(seeds / "seed-1")
    (seeds / "selectors.json").write_text(json.dumps({
        "scenario": "tiny", "seeds": [1, 2], "selectors": {"cv": {"collisions": 2}},
        "counterfactual": {"cv": {"ade": 2.0, "fde": 4.0, "plan_effect_share": 1.0, "plan_effect_share_behind": 1.0}},
        "per_run": [{"seed": 1, "cv": {"collisions": 1, "ttc_violations": 2}},
                    {"seed": 2, "cv": {"collisions": 1, "ttc_violations": 0}}]}))
    page = write_report(seeds).read_text()
    p = _Refs()
    p.feed(page)
    assert p.refs == ["seed-1/report.html"] and ">1 / 2<" in page and "per-seed" in p.tables
    with pytest.raises(UserError, match="not an output folder"):
        write_report(tmp_path)
    with pytest.raises(UserError, match="no such folder"):
        write_report(tmp_path / "nowhere")


def test_epgsim_report_command(tmp_path, capsys):
    from epgsim.cli import main

    folder = _run_dir(tmp_path / "run")
    with pytest.raises(SystemExit) as e:
        main(["report", str(folder)])
    assert e.value.code == 0 and (folder / "report.html").is_file()
    with pytest.raises(SystemExit) as e:
        main(["report", str(tmp_path / "nowhere")])
    assert e.value.code == 2 and "no such folder" in capsys.readouterr().err


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


#: appended to a copy of the page: records, once it has loaded, each image's natural width
_PROBE = ("<script>window.addEventListener('load', () => {document.body.setAttribute('data-images', "
          "Array.from(document.images).map(i => i.complete && i.naturalWidth > 0 ? 1 : 0).join(''));"
          "document.body.setAttribute('data-tables', document.querySelectorAll('table').length);});</script>")


def _loaded(page: Path) -> tuple[str, int]:
    browser = _chromium()
    out = subprocess.run([browser, "--headless", "--disable-gpu", "--no-sandbox", "--allow-file-access-from-files",
                          "--virtual-time-budget=5000", "--dump-dom", page.resolve().as_uri()],
                         capture_output=True, text=True, timeout=120)
    m = re.search(r'data-images="([01]*)"', out.stdout)
    n = re.search(r'data-tables="(\d+)"', out.stdout)
    assert m and n, out.stdout[-2000:] + out.stderr[-2000:]
    return m.group(1), int(n.group(1))


@pytest.mark.skipif(_chromium() is None, reason="no chromium found (CI installs Debian's chromium)")
def test_report_loads_in_a_headless_browser_with_every_image(tmp_path):
    folder = _run_dir(tmp_path / "run")
    page = write_report(folder).read_text()
    probe = folder / "probe.html"
    probe.write_text(page.replace("</body>", _PROBE + "</body>"))
    images, tables = _loaded(probe)
    assert images == "1" * page.count("<img ") and len(images) == 3 and tables == 7
    # the probe can fail: a missing image is reported as not loaded
    probe.write_text(page.replace("</body>", '<img src="missing.png">' + _PROBE + "</body>"))
    images, _ = _loaded(probe)
    assert images == "111" + "0"
