"""A checkpoint says what it was trained on (`epgsim.predict.checkpoint.trained_on`,
`epgsim.predict.train.data_provenance`)."""

import json

from epgsim.predict.checkpoint import trained_on
from epgsim.predict.train import data_provenance


def test_trained_on_names_the_family_the_data_and_what_it_was_fine_tuned_from():
    stage1 = {"model_name": "epg_mgcn", "data": {"scenario": "us101_onramp", "scenario_path": "scenarios/us101_onramp.yaml",
                                                "content_hash": "4142e814b8c0aaaa", "windows": 10}}
    extra = {"model_name": "epg_mgcn", "init_record": stage1,
             "data": {"scenario": "default_family", "scenario_path": "scenarios/families/default.yaml",
                      "family": ["backend", "road.lanes"], "content_hash": "abcdef0123456789", "windows": 5}}
    assert trained_on(extra) == (
        "epg_mgcn trained on family default_family (scenarios/families/default.yaml: backend, road.lanes), data "
        "abcdef012345, 5 windows; fine-tuned from epg_mgcn trained on scenario us101_onramp "
        "(scenarios/us101_onramp.yaml), data 4142e814b8c0, 10 windows")
    assert trained_on({"data": {"ngsim": True, "path": "ngsim/", "content_hash": "x"}}) == \
        "a model trained on real NGSIM CSV ngsim/, data x"


def test_data_provenance_reads_the_manifest(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({
        "schema_version": 2, "episodes": [], "content_hash": "h", "scenario_hash": "s", "failed": [],
        "scenario": "fam", "scenario_path": "f.yaml", "backend": "sumo", "family": ["road.lanes"]}))
    from epgsim.data.manifest import MANIFEST_SCHEMA_VERSION

    m = json.loads((tmp_path / "manifest.json").read_text())
    m["schema_version"] = MANIFEST_SCHEMA_VERSION
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    assert data_provenance(str(tmp_path)) == {"scenario": "fam", "scenario_path": "f.yaml", "scenario_hash": "s",
                                              "backend": "sumo", "family": ["road.lanes"]}
    assert data_provenance(str(tmp_path / "x.csv")) == {"ngsim": True}


def test_the_shipped_family_checkpoint_says_it_was_trained_on_the_family():
    from epgsim.predict import checkpoint as ck

    _, _, extra = ck.load(ck.resolve("family"))
    text = trained_on(extra)
    assert text.startswith("epg_mgcn_plan_decoder trained on family default_family (scenarios/families/default.yaml:")
    assert "fine-tuned from epg_mgcn_plan_decoder trained on data/train_us101_lib" in text
    assert ck.resolve("default").name == "default.pt" and ck.resolve("x/family.pt").as_posix() == "x/family.pt"
