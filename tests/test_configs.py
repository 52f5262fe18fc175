"""The shipped checkpoint's recipe in configs/ is the one its own metadata records."""

from __future__ import annotations

from pathlib import Path

from epgsim.predict import checkpoint as ck
from epgsim.predict.train import load_train_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _recorded(train_config: dict) -> dict:
    return load_train_config(None, **train_config).model_dump()


def test_default_recipes_equal_the_checkpoints_record():
    _, _, extra = ck.load(ck.resolve("default"))
    stage2 = load_train_config(str(CONFIGS / "default.yaml")).model_dump()
    stage1 = load_train_config(str(CONFIGS / "default_stage1.yaml")).model_dump()
    assert stage2 == _recorded(extra["train_config"])
    assert stage1 == _recorded(extra["init_record"]["train_config"])


#: files of configs/ that are not training recipes
NOT_RECIPES = {"accuracy_tables.yaml"}


def test_the_recipes_data_scenarios_validate():
    from epgsim.scenario import load_scenario

    files = sorted((CONFIGS / "data").glob("*.yaml"))
    assert [f.name for f in files] == ["us101_onramp_branches5.yaml", "us101_onramp_library.yaml"]
    for f in files:
        load_scenario(f)


def test_every_recipe_parses():
    files = [f for f in sorted(CONFIGS.glob("*.yaml")) if f.name not in NOT_RECIPES]
    assert len(files) >= 2
    for f in files:
        load_train_config(str(f))
