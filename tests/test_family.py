"""Scenario families (`epgsim.scenario_family`, `epgsim.data.family`): the same seeds draw the same
scenarios, other seeds others, every drawn scenario validates, and a family's dataset has the
same content hash for any worker count."""

import json
from pathlib import Path

import pytest
import yaml

from epgsim.data.family import draw_scenario
from epgsim.scenario import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parent.parent
FAMILY = {
    "name": "fam", "backend": "sumo", "duration_s": 12,
    "road": {"type": "straight", "lanes": 3, "length_m": 800},
    "traffic": {"warmup_s": 10, "preset": "free", "demand_vph_per_lane": [800, 800, 800]},
    "ego": {"lane": 2, "start_x_m": 300},
    "generation": {"other_egos_radius_m": 0},
    "family": [
        {"field": "road.lanes", "range": [2, 4], "integer": True},
        {"field": "road.speed_limit_mps", "range": [20.0, 30.0], "decimals": 3},
        {"field": "traffic.preset", "choices": ["free", "moderate"], "weights": [3, 1]},
        {"field": "road.type", "choices": ["straight", "onramp"]},
    ],
}


def test_same_seeds_same_scenarios_other_seeds_others_and_every_one_validates():
    s = parse_scenario(FAMILY)
    first = [draw_scenario(s, seed) for seed in range(20)]
    again = [draw_scenario(s, seed) for seed in range(20)]
    assert [d.content_hash() for d, _ in first] == [d.content_hash() for d, _ in again]
    assert len({d.content_hash() for d, _ in first}) == 20
    for d, values in first:
        assert d.family is None and d.name == "fam"
        assert d.road.lanes == values["road.lanes"] and 2 <= d.road.lanes <= 4
        assert 20.0 <= d.road.speed_limit_mps <= 30.0 and round(d.road.speed_limit_mps, 3) == d.road.speed_limit_mps
        assert d.ego.lane <= d.road.lanes - 1  # clamped to the drawn road
        assert d.traffic.demand_vph_per_lane is None or len(d.traffic.demand_vph_per_lane) == d.road.lanes
        assert (d.road.ramp is not None) == (d.road.type == "onramp")
        parse_scenario(d.model_dump(mode="json"))  # a drawn scenario is a valid scenario file
    assert {d.road.lanes for d, _ in first} == {2, 3, 4}


@pytest.mark.parametrize("variation,expected", [
    ({"field": "road.lanes"}, "family[0]: give either choices or range"),
    ({"field": "road.lanes", "range": [4, 2]}, "family[0]: range: the lower bound 4 is above the upper 2"),
    ({"field": "seed", "choices": [1, 2]}, "family[0]: field: 'seed' cannot vary within a family"),
    ({"field": "road.lanes", "choices": [2, 3], "weights": [1]}, "family[0]: weights: one per choice"),
])
def test_a_bad_variation_is_one_error_naming_it(variation, expected):
    with pytest.raises(ScenarioError) as e:
        parse_scenario({**FAMILY, "family": [variation]})
    assert any(line.startswith(expected) for line in e.value.errors), e.value.errors


def test_a_family_that_never_draws_a_valid_scenario_says_so(tmp_path):
    from epgsim.errors import UserError

    s = parse_scenario({**FAMILY, "family": [{"field": "road.length_m", "choices": [150.0]}]})
    with pytest.raises(UserError, match="family: no valid scenario in 50 draws for episode seed 3"):
        draw_scenario(s, 3)


def test_the_shipped_default_family_draws_valid_scenarios_on_both_backends():
    s = load_scenario(ROOT / "scenarios" / "families" / "default.yaml")
    drawn = [draw_scenario(s, seed)[0] for seed in range(40)]
    assert {d.backend for d in drawn} == {"sumo", "highway_env"}
    assert {d.road.type for d in drawn} == {"straight", "onramp"}
    assert {d.traffic.preset for d in drawn} == {"free", "moderate", "congested"}


@pytest.mark.slow
def test_a_familys_dataset_hash_is_the_same_for_any_worker_count(tmp_path):
    from epgsim.data.generate import generate

    f = tmp_path / "fam.yaml"
    f.write_text(yaml.safe_dump(FAMILY))
    s = load_scenario(f)
    hashes = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        generate(s, str(f), out, episodes=3, seed=7, workers=workers, progress=False)
        m = json.loads((out / "manifest.json").read_text())
        hashes.append(m["content_hash"])
        drawn = [e["drawn"] for e in m["episodes"]]
        assert [d["road.lanes"] for d in drawn] == [draw_scenario(s, e["seed"])[0].road.lanes for e in m["episodes"]]
    assert hashes[0] == hashes[1]
