"""docs/scenarios.md is generated from the scenario schema (`epgsim.scenario_doc`)."""

import subprocess
import sys
import typing
from pathlib import Path

import yaml
from pydantic import BaseModel

from epgsim import scenario_doc
from epgsim.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "scenarios.md"


def _models_in(tp) -> list[type[BaseModel]]:
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [tp]
    return [m for a in typing.get_args(tp) for m in _models_in(a)]


def _fields(model=Scenario, prefix=""):
    """(dotted path, FieldInfo, is_leaf) of every field reachable from ``model``, walked here
    independently of `scenario_doc.keys`."""
    for name, field in model.model_fields.items():
        inner = _models_in(field.annotation)
        yield prefix + name, field, not inner
        for m in inner:
            ann = field.annotation  # a list, or an optional list
            lists = typing.get_origin(ann) is list or any(typing.get_origin(a) is list for a in typing.get_args(ann))
            sep = "[]." if lists else "."
            yield from _fields(m, prefix + name + sep)


def test_doc_is_generated_from_the_schema():
    assert DOC.read_text() == scenario_doc.render_markdown(), (
        f"{DOC.relative_to(ROOT)} is out of date with epgsim/scenario.py: regenerate it with "
        f"`{scenario_doc.REGENERATE}` (from the repository root) and commit it")


def test_every_leaf_field_is_in_the_doc():
    doc = DOC.read_text()
    leaves = [path for path, _, leaf in _fields() if leaf]
    assert len(leaves) > 50
    missing = [p for p in leaves if f"| `{p}` |" not in doc]
    assert not missing, f"not in {DOC.name}: {missing}"
    # and every key the doc lists is a field of the schema
    assert {k.path for k in scenario_doc.keys()} == {p for p, _, _ in _fields()}


def test_every_field_has_a_description():
    empty = [path for path, field, _ in _fields() if not (field.description or "").strip()]
    assert not empty, f"fields without Field(description=...): {empty}"


def test_units_are_stated_in_words():
    """A field whose name carries a unit says it in words too (``_m``: "metres", ...)."""
    wrong = []
    for path, field, leaf in _fields():
        unit = scenario_doc.unit_of(path.rsplit(".", 1)[-1])
        if leaf and unit is not None and unit[1].split(" per lane")[0] not in field.description:
            wrong.append((path, unit[1]))
    assert not wrong, wrong
    assert scenario_doc.unit_of("demand_vph_per_lane") == ("veh/h per lane", "vehicles per hour per lane")
    assert scenario_doc.unit_of("accel_max_mps2") == ("m/s^2", "metres per second squared")
    assert scenario_doc.unit_of("imperfection") is None and scenario_doc.unit_of("lanes") is None


def test_doc_rows_say_type_unit_default_and_allowed_values():
    rows = {k.path: k for k in scenario_doc.keys()}
    assert rows["name"].default == "required" and rows["backend"].default == "required"
    assert rows["backend"].type == "one of `sumo`, `highway_env`"
    assert rows["road.ramp.merge_x_m"].type == "number in [50, 20000]" and rows["road.ramp.merge_x_m"].unit == "m"
    assert rows["road.ramp.merge_x_m"].default == "`400.0`"
    assert rows["road.bottleneck.start_x_m"].default == "required"
    assert rows["road.ramp"].is_section and rows["road.ramp"].type == "section or null"
    assert rows["plans"].type == "list of sections" and rows["plans[].kind"].type.startswith("one of `keep`")
    assert rows["ego.start_x_m"].default == "unset"
    assert rows["generation.imperfection_range"].default == "`[0.3, 0.8]`"
    assert rows["sampling.rate_hz"].type == "fixed: `5`" and rows["sampling.rate_hz"].unit == "Hz"


def test_doc_lists_the_shipped_scenarios():
    doc = DOC.read_text()
    files = sorted((ROOT / "scenarios").glob("*.yaml"))
    assert files
    for f in files:
        assert f"- `scenarios/{f.name}` (`name: {yaml.safe_load(f.read_text())['name']}`)" in doc


def test_main_prints_the_doc():
    p = subprocess.run([sys.executable, "-m", "epgsim.scenario_doc"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout == scenario_doc.render_markdown()
