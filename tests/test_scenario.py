import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from epgsim.cli import main
from epgsim.scenario import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parent.parent
BASE = {"name": "t", "backend": "sumo"}


def with_(path: str, value):
    """BASE with one nested key set, e.g. with_("traffic.mix.truck", 1.5)."""
    data = yaml.safe_load(yaml.safe_dump(BASE))
    keys = path.split(".")
    cur = data
    for k in keys[:-1]:
        cur = cur.setdefault(k, {})
    cur[keys[-1]] = value
    return data


MALFORMED = [
    (with_("traffic.mix.truck", 1.5), "traffic.mix.truck: must be in [0, 1]"),
    (with_("traffic.mix.car", -0.1), "traffic.mix.car: must be in [0, 1]"),
    (with_("traffic.mixx", {}), "traffic.mixx: unknown key"),
    (with_("backend", "carla"), "backend: must be one of 'sumo' or 'highway_env'"),
    ({"name": "t"}, "backend: required"),
    (with_("road.lanes", 0), "road.lanes: must be in [1, 8]"),
    (with_("road.lane_width_m", 9.0), "road.lane_width_m: must be in [2.5, 5]"),
    (with_("road.type", "roundabout"), "road.type: must be one of 'straight', 'onramp' or 'sumo_net'"),
    (with_("road.type", "onramp"), "road.ramp: required when road.type is 'onramp'"),
    (with_("ego.lane", 5), "ego.lane: must be in [0, 4] for 5 lanes"),
    (with_("traffic.preset", "rush"), "traffic.preset: must be one of 'free', 'moderate' or 'congested'"),
    (with_("traffic.demand_vph_per_lane", [1000, 1000]), "traffic.demand_vph_per_lane: needs 5 values (one per lane), got 2"),
    (with_("traffic.mix", {"car": 0.5, "truck": 0.2, "motorcycle": 0.1}), "traffic.mix: shares must sum to 1 (got 0.8)"),
    (with_("sampling.rate_hz", 10), "sampling.rate_hz: must be one of 5"),
    (with_("plans", [{"name": "a", "kind": "fly"}]), "plans[0].kind: must be one of"),
    (with_("plans", [{"name": "a", "kind": "keep"}, {"name": "a", "kind": "accelerate"}]), "plans: duplicate plan names ['a']"),
    (with_("duration_s", -5), "duration_s: must be in [1, 3600]"),
    (with_("planner", "no_colon"), "planner: must be 'module:Class'"),
    (with_("scoring.ttc_soft_s", 0.5), "scoring.ttc_soft_s: must be in [1, 10]"),
    (with_("generation.imperfection_range", [0.9, 0.5]),
     "generation.imperfection_range: the lower bound 0.9 is above the upper 0.5"),
    (with_("generation.imperfection_range", [0.5, 1.5]), "generation.imperfection_range[1]: must be in [0, 1]"),
    (with_("generation.imperfection_range", 0.5), "generation.imperfection_range: must be two numbers [lo, hi], got 0.5"),
    (with_("generation.imperfection_range", [0.1, 0.2, 0.3]), "generation.imperfection_range: must be two numbers"),
    ({**BASE, "generation": {"vary_traffic": False, "imperfection_range": [0.7, 1.0]}},
     "generation.imperfection_range: used only when generation.vary_traffic is true"),
]


@pytest.mark.parametrize("data,expected", MALFORMED, ids=[m[1].split(":")[0] for m in MALFORMED])
def test_malformed_rejected_with_field_path(data, expected):
    with pytest.raises(ScenarioError) as e:
        parse_scenario(data, "x.yaml")
    assert any(err.startswith(expected) for err in e.value.errors), e.value.errors


@pytest.mark.parametrize("data,expected", MALFORMED[:12], ids=[m[1].split(":")[0] for m in MALFORMED[:12]])
def test_validate_cli_exit_2(tmp_path, capsys, data, expected):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(SystemExit) as e:
        main(["validate", str(f)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"{f}: {expected}" in err
    assert "Traceback" not in err


def test_every_error_reported_at_once():
    data = with_("traffic.mix.truck", 2.0)
    data["road"] = {"lanes": 0}
    with pytest.raises(ScenarioError) as e:
        parse_scenario(data)
    assert len(e.value.errors) == 2


def test_yaml_syntax_error_names_line(tmp_path):
    f = tmp_path / "broken.yaml"
    f.write_text("name: t\nbackend: [sumo\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert "YAML syntax error at line" in e.value.errors[0]


def test_shipped_scenarios_validate(capsys):
    files = sorted(str(p) for p in (ROOT / "scenarios").glob("*.yaml"))
    assert {Path(f).name for f in files} >= {"us101_onramp.yaml", "i80_congested.yaml", "highway_env_mixed.yaml"}
    with pytest.raises(SystemExit) as e:
        main(["validate", *files])
    assert e.value.code == 0
    assert capsys.readouterr().out.count(": ok") == len(files)


def test_defaults_and_hash():
    s = parse_scenario(BASE)
    assert s.road.lane_width_m == 3.7
    assert s.neighbourhood.longitudinal_m == 27.43
    assert s.sampling.history_s == 3.0 and s.sampling.horizon_s == 5.0
    assert s.content_hash() == parse_scenario(dict(BASE)).content_hash()
    assert s.content_hash() != parse_scenario({**BASE, "seed": 1}).content_hash()
    # the scoring section, added later, counts only when set (older datasets keep their hashes)
    assert s.content_hash() == parse_scenario({**BASE, "scoring": {"ttc_soft_s": None}}).content_hash()
    assert s.content_hash() != parse_scenario({**BASE, "scoring": {"ttc_soft_s": 3.0}}).content_hash()
    # so does generation.imperfection_range (at its default every older dataset keeps its hash:
    # the default scenario's, pinned as the manifests of the v3 sets, generated 2026-12-14, recorded it)
    pinned = "1fa507bb592b83996170db7d8e7ba1238edbff59e476fb7fbff801838c7399c7"
    assert load_scenario(ROOT / "scenarios" / "us101_onramp.yaml").content_hash() == pinned
    assert s.content_hash() == parse_scenario({**BASE, "generation": {"imperfection_range": [0.3, 0.8]}}).content_hash()
    assert s.content_hash() != parse_scenario({**BASE, "generation": {"imperfection_range": [0.7, 1.0]}}).content_hash()


def test_vary_traffic_draws_imperfection_from_the_range():
    import numpy as np

    from epgsim.data.episodes import vary_traffic

    def drawn(rng_seed, **generation):
        s = parse_scenario({**BASE, "generation": generation})
        return vary_traffic(s, np.random.default_rng(rng_seed)).traffic.behaviour.imperfection

    # the default range: the draw made before the setting existed (until 2026-12-17; BASE has no
    # bottleneck, so the demand scale is the only draw before it)
    rng = np.random.default_rng(7)
    rng.uniform(0.8, 1.1)
    assert drawn(7) == round(float(rng.uniform(0.3, 0.8)), 3)
    assert drawn(7, imperfection_range=[1.0, 1.0]) == 1.0
    assert all(0.7 <= drawn(k, imperfection_range=[0.7, 1.0]) <= 1.0 for k in range(20))


def test_cli_subprocess_no_traceback(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("name: t\nbackend: sumo\ntraffic: {mix: {truck: 3}}\n")
    p = subprocess.run([sys.executable, "-m", "epgsim.cli", "validate", str(f)], capture_output=True, text=True)
    assert p.returncode == 2
    assert "traffic.mix.truck: must be in [0, 1]" in p.stderr
    assert "Traceback" not in p.stderr


def test_source_dir_is_remembered_but_not_content(tmp_path):
    """`load_scenario` remembers the file's directory (for `planner` modules); it is in neither
    the dump nor the hash, so the same content anywhere hashes the same."""
    text = (ROOT / "scenarios" / "i80_congested.yaml").read_text()
    (tmp_path / "sub").mkdir()
    copy = tmp_path / "sub" / "copy.yaml"
    copy.write_text(text)
    a, b = load_scenario(ROOT / "scenarios" / "i80_congested.yaml"), load_scenario(copy)
    assert a.source_dir == ROOT / "scenarios" and b.source_dir == tmp_path / "sub"
    assert a.model_dump() == b.model_dump() and "source_dir" not in a.model_dump()
    assert a.content_hash() == b.content_hash()
    assert b.model_copy(update={"seed": 3}).source_dir == tmp_path / "sub"
    assert parse_scenario(BASE).source_dir is None


def test_shipped_scenario_hashes_pinned():
    """The hashes the field descriptions must not move (recorded before they were added)."""
    pinned = {"us101_onramp.yaml": "1fa507bb592b83996170db7d8e7ba1238edbff59e476fb7fbff801838c7399c7",
              "i80_congested.yaml": "430f5cb659657498f348059e03a4337d3f7e07ca7c362fdd531ec61c21081537",
              "highway_env_mixed.yaml": "a318d97c7a7828b11c52273f240735689778f127b5797247119cdfab3fe9c0ce"}
    assert {f: load_scenario(ROOT / "scenarios" / f).content_hash() for f in pinned} == pinned
