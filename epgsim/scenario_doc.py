"""docs/scenarios.md, generated from the scenario schema (`epgsim.scenario`) so the two cannot drift.

Regenerate with::

    python -m epgsim.scenario_doc > docs/scenarios.md

`render_markdown` walks the pydantic models: every key of a scenario file as a dotted path
(``road.ramp.merge_x_m``; items of a list of sections as ``plans[].kind``) with its type and
allowed values (ranges, the values of a ``Literal``), its unit (from the field name's suffix),
its default (or "required") and its ``Field(description=...)``; then the shipped scenarios
(scenarios/*.yaml) with their ``name``. tests/test_scenario_doc.py checks that the committed
file is what this renders.
"""

from __future__ import annotations

import inspect
import sys
import types
import typing
from dataclasses import dataclass
from pathlib import Path

import annotated_types
import yaml
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined, to_jsonable_python

from epgsim.scenario import Bounds, Scenario, parse_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS_DIR = ROOT / "scenarios"
DOC_PATH = ROOT / "docs" / "scenarios.md"
REGENERATE = "python -m epgsim.scenario_doc > docs/scenarios.md"

#: unit suffix of a field name -> (symbol, the unit in words)
UNITS: dict[str, tuple[str, str]] = {
    "m": ("m", "metres"),
    "mps": ("m/s", "metres per second"),
    "mps2": ("m/s^2", "metres per second squared"),
    "s": ("s", "seconds"),
    "vph": ("veh/h", "vehicles per hour"),
    "hz": ("Hz", "hertz"),
}


@dataclass(frozen=True)
class Key:
    """One key of a scenario file."""

    path: str  # dotted, ``[]`` for the items of a list: ``plans[].kind``
    field: FieldInfo
    type: str
    unit: str  # the symbol, "" when the value has none
    default: str
    is_section: bool


def unit_of(name: str) -> tuple[str, str] | None:
    """(symbol, words) of a field name's unit suffix, e.g. ``demand_vph_per_lane`` ->
    ("veh/h per lane", "vehicles per hour per lane"); None for a name without one."""
    tokens = name.split("_")
    for i in range(1, len(tokens)):
        if tokens[i] in UNITS:
            symbol, words = UNITS[tokens[i]]
            rest = " ".join(tokens[i + 1:])
            return (f"{symbol} {rest}", f"{words} {rest}") if rest else (symbol, words)
    return None


def _num(v: float) -> str:
    """A bound as the error messages print it: 20000, 0.5."""
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def _yaml(value: object) -> str:
    """A value as it would be written in a scenario file (YAML flow style)."""
    value = to_jsonable_python(value)
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    text = yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=10**6).strip()
    return text.removesuffix("\n...").strip()


def _models_in(tp: object) -> list[type[BaseModel]]:
    """The pydantic models an annotation holds (``Ramp | None`` -> [Ramp])."""
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [tp]
    return [m for a in typing.get_args(tp) for m in _models_in(a)]


def type_text(tp: object, metadata: typing.Sequence[object] = ()) -> str:
    """An annotation in words: ``number in [0, 1]``, ``one of `a`, `b```, ``list of ...``."""
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        base, *meta = typing.get_args(tp)
        return type_text(base, [*meta, *metadata])
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        kept = [a for a in args if a is not type(None)]
        text = " or ".join(type_text(a) for a in kept)
        return f"{text} or null" if len(kept) < len(args) else text
    if origin is typing.Literal:
        values = typing.get_args(tp)
        if len(values) == 1:
            return f"fixed: `{_yaml(values[0])}`"
        return "one of " + ", ".join(f"`{_yaml(v)}`" for v in values)
    if origin is list:
        (item,) = typing.get_args(tp)
        text = type_text(item)
        if text == "section":
            return "list of sections"
        return f"list of ({text})" if " " in text else f"list of {text}s"
    if origin is tuple:
        return "[" + ", ".join(type_text(a) for a in typing.get_args(tp)) + "]"
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return "section"
    if tp is typing.Any:
        return "value"
    names = {bool: "boolean", int: "integer", float: "number", str: "string"}
    if tp not in names:
        raise TypeError(f"scenario_doc: no words for the type {tp!r}; add them to type_text")
    text = names[tp]
    for m in metadata:
        if isinstance(m, Bounds):
            text += f" in [{_num(m.lo)}, {_num(m.hi)}]"
        elif isinstance(m, annotated_types.MinLen) and m.min_length == 1:
            text += ", non-empty"
    return text


def _default_text(field: FieldInfo) -> str:
    if field.default_factory is not None:
        value = field.default_factory()
    elif field.default is PydanticUndefined:
        return "required"
    else:
        value = field.default
    if value is None:
        return "unset"
    if isinstance(value, BaseModel):
        return "(its keys' defaults)"
    if isinstance(value, list) and value and all(isinstance(v, BaseModel) for v in value):
        value = [v.model_dump(exclude_defaults=True) for v in value]
    return f"`{_yaml(value)}`"


def keys(model: type[BaseModel] = Scenario, prefix: str = "") -> list[Key]:
    """Every key of ``model``, depth first: a section, then the keys inside it."""
    out: list[Key] = []
    for name, field in model.model_fields.items():
        path = prefix + name
        inner = _models_in(field.annotation)
        unit = unit_of(name)
        out.append(Key(path, field, type_text(field.annotation, field.metadata), unit[0] if unit else "",
                       _default_text(field), bool(inner)))
        for sub in inner:
            ann = field.annotation
            is_list = typing.get_origin(ann) is list or any(typing.get_origin(a) is list for a in typing.get_args(ann))
            out.extend(keys(sub, path + ("[]." if is_list else ".")))
    return out


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _table(rows: list[Key]) -> list[str]:
    lines = ["| key | type | unit | default | description |", "|---|---|---|---|---|"]
    for k in rows:
        lines.append("| " + " | ".join(_cell(c) for c in (f"`{k.path}`", k.type, k.unit or "-", k.default,
                                                            k.field.description or "")) + " |")
    return lines


def _docstring(model: type[BaseModel]) -> str:
    return " ".join(inspect.cleandoc(model.__doc__ or "").split())


def _header_comment(path: Path) -> str:
    """The comment lines a scenario file opens with, as one paragraph."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    return " ".join(" ".join(lines).split())


def shipped_scenarios(directory: Path = SCENARIOS_DIR) -> list[tuple[str, str, str]]:
    """(path relative to the repository, ``name``, opening comment) of scenarios/*.yaml."""
    out = []
    for p in sorted(directory.glob("*.yaml")):
        data = yaml.safe_load(p.read_text()) or {}
        name = data.get("name", "") if isinstance(data, dict) else ""
        rel = p.relative_to(ROOT).as_posix() if p.is_relative_to(ROOT) else p.name
        out.append((rel, str(name), _header_comment(p)))
    return out


#: the example of the smallest scenario (rendering fails if it stops validating)
MINIMAL = {"name": "my_scenario", "backend": "sumo"}

INTRO = """\
A scenario is a YAML file that the commands take as their argument (`epgsim validate FILE` checks
one). It is validated by a pydantic schema (`epgsim.scenario`): unknown keys are rejected, and
every error names the key's path (`traffic.mix.truck: must be in [0, 1]`), all of them at once.

- Units are in the key names and stated below: `_m` metres, `_mps` metres per second, `_mps2`
  metres per second squared, `_s` seconds, `_vph` vehicles per hour, `_hz` hertz.
- Lanes are numbered from the left, 0 = leftmost; x runs along the road from its start.
- A key left out takes its default; a section left out takes the defaults of all its keys.
  "unset" is a key left out (or `null`), with the meaning its description gives.
- `plans[].key` is a key of each item of the list `plans`.
- A scenario's content hash (`Scenario.content_hash`, recorded with datasets and runs) covers its
  validated content with defaults filled in, never its formatting or these descriptions."""


def render_markdown() -> str:
    """docs/scenarios.md: every key of a scenario file, then the shipped scenarios."""
    all_keys = keys()
    required = [k.path for k in all_keys if "." not in k.path and "[]" not in k.path and k.default == "required"]
    lines = [
        "# Scenario files",
        "",
        f"<!-- Generated from epgsim/scenario.py by `{REGENERATE}`; do not edit by hand. -->",
        "",
        INTRO,
        "",
        "The smallest valid scenario sets only the required top-level keys ("
        + ", ".join(f"`{p}`" for p in required) + "):",
        "",
        "```yaml",
        yaml.safe_dump(parse_scenario(MINIMAL) and MINIMAL, sort_keys=False).strip(),  # it must validate
        "```",
        "",
        "## Top-level keys",
        "",
        *_table([k for k in all_keys if "." not in k.path and "[]" not in k.path and not k.is_section]),
    ]
    for name, field in Scenario.model_fields.items():
        models = _models_in(field.annotation)
        if not models:
            continue
        rows = [k for k in all_keys if k.path == name or k.path.startswith((name + ".", name + "[]."))]
        lines += ["", f"## `{name}`", "", _docstring(models[0]), "", *_table(rows)]
    lines += ["", "## Shipped scenarios", ""]
    for rel, name, comment in shipped_scenarios():
        lines.append(f"- `{rel}` (`name: {name}`)" + (f": {comment}" if comment else ""))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(render_markdown())
