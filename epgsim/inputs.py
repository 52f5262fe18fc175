"""The boundary for the text files epgsim reads (scenarios, training configs, manifests, tables).

Every file is read as bytes, size-checked and decoded (UTF-8, no NUL bytes) before it is
parsed; YAML is parsed with limits (nesting depth and alias uses bounded: a few kilobytes of
aliases cannot expand into gigabytes) and duplicate keys are an error, not "the last one wins";
JSON likewise (duplicate keys, depth, no NaN or infinities). A failure raises `InputError`:
one message naming the file, and where it can, the line and the key.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from epgsim.errors import UserError

#: the largest text file read by default [bytes]: scenarios and configs are a few kilobytes
MAX_TEXT_BYTES = 1 << 20
#: the deepest nesting of mappings and lists accepted
MAX_DEPTH = 32
#: the most alias uses (``*name``) in one YAML file
MAX_ALIASES = 100


class InputError(UserError):
    """A file that cannot be read as what it should be; the message names the file."""

    def __init__(self, path: str | Path, message: str):
        self.path = str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")


def read_text(path: str | Path, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The file's text: it must exist, be a regular file of at most ``max_bytes`` bytes, be
    UTF-8 and hold no NUL byte."""
    p = Path(path)
    try:
        if not p.is_file():
            raise InputError(p, "no such file" if not p.exists() else "not a regular file")
        size = p.stat().st_size
        if size > max_bytes:
            raise InputError(p, f"too large ({size:,} bytes; at most {max_bytes:,})")
        data = p.read_bytes()[:max_bytes + 1]
    except OSError as e:
        raise InputError(p, f"cannot read: {e.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(p, f"not UTF-8 text (byte {e.start})") from None
    if "\x00" in text:
        raise InputError(p, f"not text: a NUL byte at character {text.index(chr(0))}")
    return text


class _LimitedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with a bounded depth and alias count and no duplicate keys."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise yaml.composer.ComposerError(None, None, f"more than {MAX_ALIASES} aliases",
                                                  self.peek_event().start_mark)
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels",
                                                  self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                hash(key)
            except TypeError:
                raise yaml.constructor.ConstructorError(None, None, "a key that is not a plain value",
                                                        key_node.start_mark) from None
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (also at line {seen[key] + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


def _alias_expansion_bounded(node, budget: list[int]) -> None:
    """Raise when the composed document, aliases expanded, has more than ``budget`` nodes."""
    stack, visits = [node], 0
    while stack:
        n = stack.pop()
        visits += 1
        if visits > budget[0]:
            raise yaml.YAMLError(f"more than {budget[0]:,} values once its aliases are expanded")
        if isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                stack += [k, v]
        elif isinstance(n, yaml.SequenceNode):
            stack += n.value


#: the most values a YAML document may hold once its aliases are expanded
MAX_EXPANDED_VALUES = 100_000


def parse_yaml(text: str, path: str | Path) -> object:
    """A YAML document, parsed with the limits of this module; `InputError` on any problem."""
    try:
        loader = _LimitedLoader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _alias_expansion_bounded(node, [MAX_EXPANDED_VALUES])
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.reader.ReaderError as e:  # a character YAML does not allow (a control character)
        char = chr(e.character) if isinstance(e.character, int) else e.character
        raise InputError(path, f"YAML error: character {char!r} at position {e.position} is not allowed in YAML") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or str(e).split("\n")[0]
        kind = "YAML syntax error" if isinstance(e, (yaml.scanner.ScannerError, yaml.parser.ParserError)) else "YAML error"
        raise InputError(path, f"{kind}{where}: {problem}") from None
    except RecursionError:
        raise InputError(path, f"YAML error: nested deeper than {MAX_DEPTH} levels") from None
    except (ValueError, TypeError, AttributeError, KeyError, IndexError, OverflowError) as e:
        # a scalar its type's constructor refuses: a date 2020-02-30, `!!int 0.1`, an integer of
        # more digits than Python converts
        raise InputError(path, f"YAML error: a value that cannot be read ({type(e).__name__}: "
                               f"{str(e).splitlines()[0] if str(e) else 'no detail'})") from None


def load_yaml(path: str | Path, max_bytes: int = MAX_TEXT_BYTES) -> object:
    """`read_text` then `parse_yaml`."""
    return parse_yaml(read_text(path, max_bytes), path)


def _no_duplicates(path):
    def pairs(items):
        out = {}
        for k, v in items:
            if k in out:
                raise InputError(path, f"duplicate key {k!r}")
            out[k] = v
        return out

    return pairs


def _depth(value, limit: int) -> int:
    stack, deepest = [(value, 1)], 0
    while stack:
        v, d = stack.pop()
        deepest = max(deepest, d)
        if deepest > limit:
            break
        if isinstance(v, dict):
            stack += [(x, d + 1) for x in v.values()]
        elif isinstance(v, list):
            stack += [(x, d + 1) for x in v]
    return deepest


def load_json(path: str | Path, max_bytes: int = MAX_TEXT_BYTES) -> object:
    """A JSON file, read through `read_text`: duplicate keys, NaN and infinities, and nesting
    deeper than `MAX_DEPTH` are errors."""
    text = read_text(path, max_bytes)

    def constant(name: str):
        raise InputError(path, f"not standard JSON: {name}")

    try:
        value = json.loads(text, object_pairs_hook=_no_duplicates(path), parse_constant=constant)
    except json.JSONDecodeError as e:
        raise InputError(path, f"JSON error at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except ValueError as e:  # an integer of more digits than Python converts
        raise InputError(path, f"JSON error: a value that cannot be read ({str(e).splitlines()[0]})") from None
    except RecursionError:
        raise InputError(path, f"JSON error: nested deeper than {MAX_DEPTH} levels") from None
    if _depth(value, MAX_DEPTH) > MAX_DEPTH:
        raise InputError(path, f"JSON error: nested deeper than {MAX_DEPTH} levels")
    return value


def json_ready(value):
    """``value`` (what a YAML file gave) as JSON can hold it, for strict validation: mapping keys
    as text, values JSON has no type for (a date, a set) as their text, so that a schema refuses
    them with its own message instead of failing to encode them."""
    if isinstance(value, dict):
        return {k if isinstance(k, str) else str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if value is None or isinstance(value, (str, bool, int, float)):
        return value
    return str(value)


def _format_loc(loc: tuple) -> str:
    parts = []
    for p in loc:
        if isinstance(p, int):
            parts.append(f"[{p}]")
        elif p.startswith(("function-after", "literal[", "function-")):
            continue
        else:
            parts.append(("." if parts else "") + p)
    return "".join(parts) or "(top level)"


def format_validation_error(err: dict) -> str:
    """One pydantic error as ``field.path: message`` (the project's wording)."""
    loc = _format_loc(err["loc"])
    if not loc.isprintable():  # a key with a line break or a control character: one line all the same
        loc = repr(loc)
    kind = err["type"]
    if kind == "string_pattern_mismatch" and loc == "name":
        return f"{loc}: must be a plain file name (letters, digits, '_', '-', '.'; starting with a letter or digit)"
    if kind == "extra_forbidden":
        return f"{loc}: unknown key"
    if kind == "missing":
        return f"{loc}: required"
    if kind == "literal_error":
        return f"{loc}: must be one of {err['ctx']['expected']}"
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    return f"{loc}: {msg[0].lower() + msg[1:]}"
