"""Helpers of tests/test_fuzz.py: the hypothesis profiles, the mutation strategies of the
shipped inputs (scenarios, training configs, manifests, NGSIM CSV), the known findings left out
until they are fixed, and `python tests/fuzz_support.py` (`make fuzz`): rounds of the suite under
the ``fuzz`` profile, each with a fresh seed, for ``FUZZ_MINUTES`` (default 10).

Profiles (``HYPOTHESIS_PROFILE``, default ``ci``):

- ``ci`` (``make test``): a few dozen examples per in-process test, a handful per CLI test,
  derandomized (the same examples on every run), no example database;
- ``fuzz`` (``make fuzz``): 10x the examples (CLI tests 4-5x) per round (times ``FUZZ_SCALE``),
  random seeds, failing examples kept in ``.hypothesis/`` (replayed first by the next round);
  a round takes about 4 minutes on 2 cores, and no round starts with less than half a round's
  time left.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import datetime
import io
import os
import re
import signal
import sys
import time
from pathlib import Path

import yaml
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent
#: the real NGSIM excerpts: CI has ../shared beside the checkout at the same relative path
NGSIM_DEV_DIR = ROOT.parent / "shared" / "data" / "ngsim_us101_dev"

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
_COMMON = dict(suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.filter_too_much], print_blob=True)
settings.register_profile("ci", derandomize=True, database=None, deadline=None, **_COMMON)
settings.register_profile("fuzz", derandomize=False, deadline=None, **_COMMON)
settings.load_profile(PROFILE if PROFILE in ("ci", "fuzz") else "ci")


def examples(ci: int, fuzz: int | None = None) -> settings:
    """The settings of one test: ``ci`` examples under the ci profile, ``fuzz`` (default 10x)
    under the fuzz profile, times ``FUZZ_SCALE`` (default 1)."""
    n = ci if PROFILE != "fuzz" else (fuzz if fuzz is not None else 10 * ci)
    if PROFILE == "fuzz":
        n = max(1, round(n * float(os.environ.get("FUZZ_SCALE", "1"))))
    return settings(max_examples=n)


# --------------------------------------------------------------------------------------------
# known findings: bugs the suite found that are not fixed yet. An example that fails with exactly
# that exception (type, message, and where given a place in its traceback) is rejected
# (`hypothesis.reject`) instead of failing, so that the suite passes meanwhile; delete the entry
# once the fix is in, and the suite checks that input again. FUZZ_KNOWN=1 fails on them too (to
# check a fix before deleting its entry). Entries: key -> (exception types, message pattern,
# traceback substring or "").

KNOWN_FINDINGS: dict[str, tuple[str, str, str]] = {
    # none open. Found by this suite and fixed (commit e37cf20), for the record: YAML values their
    # constructors refuse (2020-02-30, !!int 0.1), 5000-digit integers (YAML and JSON), control
    # characters (a two-line message), date keys, keys with line breaks, a training seed beyond
    # 2**64, a missing pair_data, training messages without the file, an epoch without a finite
    # validation ADE, NGSIM ids / lanes / coordinates beyond int64 / int16 / float32, and SUMO's
    # ego departing faster than a bottleneck at the road's start allows.
    # An entry looks like:
    # "F1-date-key": ("TypeError", r"keys must be str, int, float, bool or None, not date", ""),
}


def known_finding(exc_type: str, message: str, tb: str = "") -> str | None:
    """The key of the known finding an exception is (its type name, message and formatted
    traceback), or None (also None for all of them with FUZZ_KNOWN=1)."""
    if os.environ.get("FUZZ_KNOWN") == "1":
        return None
    for key, (types, pattern, where) in KNOWN_FINDINGS.items():
        if re.fullmatch(types, exc_type) and re.search(pattern, message) and where in tb:
            return key
    return None


def known_in_traceback(stderr: str) -> str | None:
    """`known_finding` of a traceback printed on stderr (its last exception line)."""
    for line in reversed(stderr.strip().split("\n")):
        m = re.match(r"^([A-Za-z_][\w.]*(?:Error|Exception|Exit)): (.*)$", line)
        if m:
            return known_finding(m.group(1).rsplit(".", 1)[-1], m.group(2), stderr)
    return None


@contextlib.contextmanager
def findings():
    """Around a test's body: an exception (an assertion of the test too) that is a known finding
    rejects the example; any other propagates."""
    import traceback

    from hypothesis import reject

    try:
        yield
    except Hang:
        raise
    except Exception as e:  # noqa: BLE001
        if known_finding(type(e).__name__, str(e), "".join(traceback.format_tb(e.__traceback__))):
            reject()
        raise


# --------------------------------------------------------------------------------------------
# a bound on time in the test process (SIGALRM: a hang is a failure with a clear message)


class Hang(Exception):
    pass


@contextlib.contextmanager
def time_bound(seconds: float, what: str):
    """Raise `Hang` if the block runs longer than ``seconds`` (main thread only)."""

    def alarm(signum, frame):
        raise Hang(f"{what}: still running after {seconds:g} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# --------------------------------------------------------------------------------------------
# values and structural mutations of a loaded document (dict)

#: strings the inputs use as values, so that mutations also try valid values of other fields
ENUM_STRINGS = ("sumo", "highway_env", "straight", "onramp", "free", "moderate", "congested", "keep",
                "accelerate", "decelerate", "change_left", "change_right", "decelerate_left",
                "drawn", "library", "default", "epg_mgcn", "vlstm", "no_plan", "A3",
                "epg_mgcn_plan_decoder", "results/runs", "planners.library:LibraryPlanner", "a:B", "",
                " ", "-", "..", "/", "x" * 81, "ok", "1", "1.5", "true", "null", "\u00e9\u4e2d", "a\nb")
#: numbers at the edges of the fields' ranges and of the machine's types
EDGE_NUMBERS = (0, 1, -1, 2, 3, 5, 7, 8, 9, 0.5, 1.0, 0.1, 1e-9, -1e-9, 0.3, 1.5, 4.0, 12.0, 29.06, 45.0,
                50.0, 100.0, 200.0, 400.0, 1000.0, 1200.0, 2000.0, 3600.0, 20000.0, 1e6, 1e308, -1e308,
                2**31 - 1, 2**31, 2**32, 2**53 + 1, 2**63 - 1, 2**63, 2**64, -(2**63), 10**30, 10**300,
                float("nan"), float("inf"), float("-inf"))


def _keys(known: tuple[str, ...] = ()) -> st.SearchStrategy:
    """Mapping keys YAML can hold: text (and the document's own key names), numbers, bools,
    None, dates."""
    return st.one_of(st.text(max_size=12), st.sampled_from(known or ("x",)), st.integers(-5, 5),
                     st.floats(allow_nan=False, width=32), st.booleans(), st.none(), st.dates())


def values(known_keys: tuple[str, ...] = ()) -> st.SearchStrategy:
    """Any JSON/YAML value: scalars of every type, edge numbers, enum strings, small nests."""
    scalar = st.one_of(
        st.none(), st.booleans(), st.integers(), st.sampled_from(EDGE_NUMBERS),
        st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20), st.sampled_from(ENUM_STRINGS),
        st.dates(), st.datetimes(), st.binary(max_size=8),
    )
    return st.recursive(scalar, lambda c: st.lists(c, max_size=4)
                        | st.dictionaries(_keys(known_keys), c, max_size=4), max_leaves=8)


def _paths(obj, prefix=()):
    """Every path (tuple of keys and indices) into ``obj``, the root () first."""
    out = [prefix]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _paths(v, prefix + (i,))
    return out


def _get(obj, path):
    for p in path:
        obj = obj[p]
    return obj


def _all_keys(obj) -> tuple[str, ...]:
    return tuple(sorted({str(p[-1]) for p in _paths(obj) if p and isinstance(p[-1], str)})) or ("x",)


@st.composite
def mutate_doc(draw, doc):
    """``doc`` (a deep copy) with 1-3 structural mutations: a value replaced by one of another
    type or an edge value, a key dropped, an unknown key added, a value nested deeply, a
    value copied under another key, the whole document replaced."""
    doc = copy.deepcopy(doc)
    keys = _all_keys(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        op = draw(st.sampled_from(["replace", "replace", "replace", "drop", "unknown", "nest", "copy", "root"]))
        if op == "root":
            doc = draw(values(keys))
            continue
        inner = [p for p in paths if p]
        if not inner:
            doc = draw(values(keys))
            continue
        path = draw(st.sampled_from(inner))
        parent = _get(doc, path[:-1])
        last = path[-1]
        if op == "replace":
            parent[last] = draw(values(keys))
        elif op == "drop":
            del parent[last]
        elif op == "unknown":
            target = _get(doc, path) if isinstance(_get(doc, path), dict) else parent
            if isinstance(target, dict):
                target[draw(_keys(keys))] = draw(values(keys))
            else:
                target.append(draw(values(keys)))
        elif op == "nest":
            v = parent[last]
            for _ in range(draw(st.integers(1, 40))):
                v = draw(st.sampled_from([lambda x: [x], lambda x: {"a": x}]))(v)
            parent[last] = v
        elif op == "copy":
            src = draw(st.sampled_from(inner))
            with contextlib.suppress(KeyError, IndexError, TypeError):
                parent[last] = copy.deepcopy(_get(doc, src))
    return doc


@st.composite
def mild_mutate_doc(draw, doc):
    """``doc`` (a deep copy) with 1-2 mutations that often keep it valid, so that the runs behind
    the loaders get exercised too: a number scaled or moved by one, a boolean flipped, a string
    replaced by another field's value, an edge number, a key dropped."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 2))):
        leaves = [p for p in _paths(doc) if p and not isinstance(_get(doc, p), (dict, list))]
        if not leaves:
            break
        path = draw(st.sampled_from(leaves))
        parent, last = _get(doc, path[:-1]), path[-1]
        v = parent[last]
        op = draw(st.sampled_from(["value", "value", "value", "edge", "drop"]))
        if op == "drop":
            del parent[last]
        elif op == "edge":
            parent[last] = draw(st.sampled_from(EDGE_NUMBERS))
        elif isinstance(v, bool):
            parent[last] = not v
        elif isinstance(v, int):
            parent[last] = draw(st.sampled_from([v - 1, v + 1, 0, 1, 2 * v, v // 2, 10 * v]))
        elif isinstance(v, float):
            parent[last] = v * draw(st.sampled_from([0.0, 0.1, 0.5, 0.9, 1.1, 2.0, 10.0, -1.0]))
        elif isinstance(v, str):
            parent[last] = draw(st.sampled_from(ENUM_STRINGS))
        else:
            parent[last] = draw(st.sampled_from(EDGE_NUMBERS))
    return doc


def dump_yaml(doc, flow: bool | None = None) -> str:
    """``doc`` as YAML text (safe_dump; bytes go in as !!binary, dates as YAML timestamps)."""
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, default_flow_style=flow, width=10_000)


# --------------------------------------------------------------------------------------------
# text and byte mutations

#: snippets inserted into YAML text: YAML syntax, tags, aliases, bytes that are not UTF-8 text
YAML_SNIPPETS = (
    b"\x00", b"\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\xef\xbb\xbf", b"\t", b"\r", b"\n", b"&a ", b"*a",
    b"*nope ", b"!!binary ", b"!!set ", b"!!omap ", b"!!timestamp ", b"!!float ", b"!!int ", b"!!str ",
    b"!!python/object:os.system ", b"!custom ", b"<<: ", b": ", b"- ", b"{", b"}", b"[", b"]", b"'", b'"',
    b"%YAML 1.1\n", b"---\n", b"...\n", b"? ", b"|\n", b">\n", b"#", b"~", b"\\", b",", b"\x85", b"\xe2\x80\xa8",
    b"2020-01-01", b"0x1F", b"0o17", b"1_000", b"1e400", b".nan", b"-.inf", b"yes", b"no", b"on", b"off",
)


def _alias_bomb(levels: int) -> bytes:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    return ("\n".join(lines) + "\n").encode()


@st.composite
def mutate_bytes(draw, data: bytes, snippets=YAML_SNIPPETS):
    """``data`` with 1-3 text/byte mutations: truncated, bytes flipped, a snippet inserted, a line
    duplicated (a duplicate key), deleted or moved, a second document, a huge number, deep
    nesting, an alias bomb, a BOM or CRLF line ends, or replaced by random bytes."""
    for _ in range(draw(st.integers(1, 3))):
        n = len(data)
        op = draw(st.sampled_from(["truncate", "flip", "insert", "insert", "dupline", "delline", "moveline",
                                   "doc", "bignum", "deep", "bomb", "bom", "crlf", "random", "oversize"]))
        pos = draw(st.integers(0, n)) if n else 0
        lines = data.split(b"\n")
        if op == "truncate":
            data = data[:pos]
        elif op == "flip" and n:
            b = bytearray(data)
            for _ in range(draw(st.integers(1, 4))):
                i = draw(st.integers(0, n - 1))
                b[i] ^= draw(st.integers(1, 255))
            data = bytes(b)
        elif op == "insert":
            data = data[:pos] + draw(st.sampled_from(snippets)) + data[pos:]
        elif op == "dupline" and lines:
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines)))
            lines.insert(j, lines[i])
            data = b"\n".join(lines)
        elif op == "delline" and lines:
            del lines[draw(st.integers(0, len(lines) - 1))]
            data = b"\n".join(lines)
        elif op == "moveline" and len(lines) > 1:
            line = lines.pop(draw(st.integers(0, len(lines) - 1)))
            lines.insert(draw(st.integers(0, len(lines))), line)
            data = b"\n".join(lines)
        elif op == "doc":
            data = data + b"\n---\n" + draw(st.sampled_from([b"x: 1\n", data, b"- 1\n", b""]))
        elif op == "bignum":
            digits = draw(st.sampled_from([20, 400, 4000, 5000]))
            num = b"1" + b"0" * (digits - 1)
            data = data[:pos] + draw(st.sampled_from([num, b"-" + num, num + b".5", num + b"e1"])) + data[pos:]
        elif op == "deep":
            k = draw(st.sampled_from([10, 31, 33, 64, 1000, 100_000]))
            kind = draw(st.sampled_from([(b"[", b"]"), (b"{a: ", b"}"), (b"- ", b"")]))
            if kind[0] == b"- ":
                nest = b"".join(b"  " * i + b"-\n" for i in range(min(k, 2000))) + b"  " * min(k, 2000) + b"1\n"
            else:
                nest = kind[0] * k + b"1" + kind[1] * k
            data = data[:pos] + nest + data[pos:]
        elif op == "bomb":
            data = _alias_bomb(draw(st.integers(2, 9))) + data
        elif op == "bom":
            data = b"\xef\xbb\xbf" + data
        elif op == "crlf":
            data = data.replace(b"\n", b"\r\n")
        elif op == "random":
            data = draw(st.binary(max_size=300))
        elif op == "oversize":
            data = data + b"#" + b"x" * (1 << 20) + b"\n"
    return data


@st.composite
def mutated_yaml(draw, corpus: list[tuple[dict, bytes]], mild: bool | None = False):
    """Bytes of a mutated YAML file: one of ``corpus`` (document, original bytes) with
    structural mutations (dumped block or flow style), text mutations, or both; ``mild``
    (None: drawn) only `mild_mutate_doc`."""
    doc, raw = draw(st.sampled_from(corpus))
    if mild is None:
        mild = draw(st.booleans())
    if mild:
        return dump_yaml(draw(mild_mutate_doc(doc))).encode()
    mode = draw(st.sampled_from(["doc", "doc", "bytes", "both"]))
    data = raw
    if mode in ("doc", "both"):
        data = dump_yaml(draw(mutate_doc(doc)), flow=draw(st.sampled_from([None, False, True]))).encode()
    if mode in ("bytes", "both"):
        data = draw(mutate_bytes(data))
    return data


class Corpus(list):
    """A list of base inputs, shown by its size only in hypothesis's reports."""

    def __repr__(self) -> str:
        return f"<{len(self)} base inputs>"


def yaml_corpus(files) -> Corpus:
    """(document, bytes) of each file."""
    return Corpus((yaml.safe_load(Path(f).read_bytes()), Path(f).read_bytes()) for f in files)


def scenario_files() -> list[Path]:
    return sorted((ROOT / "scenarios").glob("*.yaml")) + sorted((ROOT / "configs" / "data").glob("*.yaml"))


def train_config_files() -> list[Path]:
    """The shipped training configs: configs/*.yaml that load as one."""
    from epgsim.predict.train import load_train_config

    out = []
    for f in sorted((ROOT / "configs").glob("*.yaml")):
        try:
            load_train_config(str(f))
        except Exception:  # noqa: BLE001 - not a training config (e.g. accuracy_tables.yaml)
            continue
        out.append(f)
    return out


# --------------------------------------------------------------------------------------------
# NGSIM CSV


def ngsim_row(vid, j, local_x, local_y, length, width, v_class, vel, lane_id, t0=1000):
    """One NGSIM row at 10 Hz frame j (Global_Time t0 + 100 j), as tests/test_ngsim.py's `_row`."""
    return [vid, j + 1, 10, t0 + 100 * j, local_x, local_y, 0.0, 0.0, length, width, v_class,
            vel, 0.0, lane_id, 0, 0, 0.0, 0.0]


def synthetic_ngsim_rows(frames: int = 90) -> list[list[str]]:
    """Header and rows of a small NGSIM file: 5 vehicles (cars, a truck, a motorcycle) on 3
    lanes for ``frames`` frames at 10 Hz: about 25 windows."""
    from epgsim.data.ngsim import NGSIM_COLUMNS

    rows = []
    for k, (lane, x0, v, cls, length) in enumerate([(1, 100, 50, 2, 15), (2, 60, 45, 3, 40), (2, 160, 45, 2, 15),
                                                    (3, 120, 40, 1, 7), (1, 30, 50, 2, 16)]):
        lx = 6 + 12 * (lane - 1)
        rows += [ngsim_row(10 + k, j, lx, x0 + v * 0.1 * j, length, 6.0, cls, v, lane) for j in range(frames)]
    return [list(NGSIM_COLUMNS)] + [[f"{c:g}" if isinstance(c, float) else str(c) for c in r] for r in rows]


def real_ngsim_rows(max_vehicles: int = 6) -> list[list[str]] | None:
    """Header and the rows of the first ``max_vehicles`` vehicles of a real US-101 excerpt
    (``NGSIM_DEV_DIR``), or None where the excerpts are missing."""
    f = NGSIM_DEV_DIR / "USA_US101-10_1_T-1.csv"
    if not f.is_file():
        return None
    rows = list(csv.reader(io.StringIO(f.read_text())))
    header, body = rows[0], rows[1:]
    keep = []
    for r in body:
        if r[0] not in keep:
            if len(keep) == max_vehicles:
                continue
            keep.append(r[0])
    return [header] + [r for r in body if r[0] in keep]


def csv_bytes(rows: list[list[str]], lineterminator: str = "\n") -> bytes:
    buf = io.StringIO()
    csv.writer(buf, lineterminator=lineterminator).writerows(rows)
    return buf.getvalue().encode()


NGSIM_TOKENS = ("", " ", "nan", "NaN", "inf", "-inf", "0", "-0", "-1", "1", "2", "3", "4", "9", "1.5", "0.5",
                "1e308", "-1e308", "1e300", "-1e300", "1e20", "1e-300", "32767", "32768", "40000", "65536",
                "2147483648", "9223372036854775808", "9" * 25, "abc", "0x10", "1_000", "\u0661", "1.",
                "12", "100", "1e9", "1e15", "1e17", "-100", "\"", "a,b", "\x00", "\u00e9")


#: the columns the reader needs (`epgsim.data.ngsim.REQUIRED_COLUMNS`)
REQUIRED = ("Vehicle_ID", "Global_Time", "Local_X", "Local_Y", "v_length", "v_Width", "v_Class", "v_Vel", "Lane_ID")
#: single values far off (glitches)
NGSIM_SPIKES = ("1e300", "-1e300", "1e38", "3.5e38", "1e20", "-1e20", "1e9", "1e6", "-1e6", "0", "-1", "40000", "1e-300")
#: NGSIM values that a real file could hold (the mild mutations)
NGSIM_MILD_TOKENS = ("0", "1", "2", "3", "4", "5", "-1", "0.5", "1.5", "7", "12", "15", "40", "100", "1000", "-100")


@st.composite
def mutated_ngsim(draw, bases: list[list[list[str]]], mild: bool | None = False):
    """Bytes of a mutated NGSIM CSV: one of ``bases`` (header + rows) with 1-3 structural
    mutations (cells, whole columns, column scales and offsets, header names, row order and
    count, field counts) and sometimes byte mutations on top; ``mild`` (None: drawn): only
    mutations that often keep the file readable (plausible values, scales, rows removed,
    duplicated or reordered), so that the windows and the models behind the reader get exercised."""
    rows = copy.deepcopy(draw(st.sampled_from(bases)))
    header = rows[0]
    if mild is None:
        mild = draw(st.booleans())
    ops = ["cell", "cell", "spike", "column", "scale", "offset", "header", "dropcol", "dupcol", "swapcols",
           "delrows", "duprows", "shuffle", "head", "short", "long", "empty"]
    if mild:
        ops = ["cell", "spike", "column", "scale", "offset", "delrows", "duprows", "shuffle", "long"]
    tokens = NGSIM_MILD_TOKENS if mild else NGSIM_TOKENS
    for _ in range(draw(st.integers(1, 2 if mild else 3))):
        body = rows[1:]
        ncol = len(rows[0]) if rows else 0
        op = draw(st.sampled_from(ops))
        required = [i for i, h in enumerate(rows[0]) if h in REQUIRED] if rows else []
        if required and draw(st.booleans()):  # the columns the reader uses, more often
            col = draw(st.sampled_from(required))
        else:
            col = draw(st.integers(0, max(ncol - 1, 0)))
        if op == "spike" and body and required:  # one value far off: a glitch in a recording
            col = draw(st.sampled_from(required))
            r = draw(st.integers(1, len(body)))
            if col < len(rows[r]):
                rows[r][col] = draw(st.sampled_from(NGSIM_SPIKES))
        elif op == "cell" and body:
            r = draw(st.integers(1, len(body)))
            if col < len(rows[r]):
                rows[r][col] = draw(st.sampled_from(tokens) if mild else st.sampled_from(tokens) | st.text(max_size=6))
        elif op == "column" and body:
            tok = draw(st.sampled_from(tokens))
            lo = draw(st.integers(1, len(body)))
            hi = draw(st.integers(lo, len(body)))
            for r in rows[lo:hi + 1]:
                if col < len(r):
                    r[col] = tok
        elif op in ("scale", "offset") and body:
            f = draw(st.sampled_from([0.5, 0.9, 1.1, 2.0, -1.0, 0.3048, 3.2808] if mild else
                                     [0.0, -1.0, 0.001, 0.3048, 0.5, 1.5, 2.0, 3.2808, 10.0, 1e6, 1e12, 1e300]))
            for r in rows[1:]:
                if col < len(r):
                    with contextlib.suppress(ValueError, OverflowError):
                        x = float(r[col])
                        r[col] = repr(x * f if op == "scale" else x + f)
        elif op == "header" and ncol:
            rows[0][col] = draw(st.sampled_from(header + ["", "x", " Vehicle_ID", "vehicle_id", "\ufeffVehicle_ID"]))
        elif op == "dropcol" and ncol:
            for r in rows:
                if col < len(r):
                    del r[col]
        elif op == "dupcol" and ncol:
            for r in rows:
                if col < len(r):
                    r.insert(col, r[col])
        elif op == "swapcols" and ncol > 1:
            other = draw(st.integers(0, ncol - 1))
            for r in rows:
                if col < len(r) and other < len(r):
                    r[col], r[other] = r[other], r[col]
        elif op == "delrows" and body:
            lo = draw(st.integers(1, len(body)))
            hi = draw(st.integers(lo, min(len(body), lo + draw(st.sampled_from([1, 10, 100, 10_000])))))
            del rows[lo:hi + 1]
        elif op == "duprows" and body:
            r = draw(st.integers(1, len(body)))
            rows[r:r] = [list(rows[r])] * draw(st.integers(1, 5))
        elif op == "shuffle" and body:
            rows = [rows[0]] + draw(st.permutations(body))
        elif op == "head":
            rows = rows[:draw(st.integers(0, 3))]
        elif op == "short" and body:
            r = draw(st.integers(1, len(body)))
            rows[r] = rows[r][:draw(st.integers(0, max(len(rows[r]) - 1, 0)))]
        elif op == "long" and body:
            r = draw(st.integers(1, len(body)))
            rows[r] = rows[r] + ["1"] * draw(st.integers(1, 5))
        elif op == "empty":
            rows = []
    data = csv_bytes(rows, draw(st.sampled_from(["\n", "\r\n"])))
    if not mild and draw(st.integers(0, 4)) == 0:
        data = draw(mutate_bytes(data, snippets=(b"\x00", b"\xff", b"\xc3\x28", b"\xef\xbb\xbf", b'"', b",",
                                                 b"\n", b"\r", b"\x85", b"nan", b"1e400", b"-")))
    return data


# --------------------------------------------------------------------------------------------
# manifests


@st.composite
def mutated_manifest(draw, manifest: dict, raw: bytes):
    """Bytes of a mutated manifest.json (structural mutations dumped as JSON, or text mutations of
    the original text)."""
    import json

    mode = draw(st.sampled_from(["doc", "doc", "bytes", "both"]))
    data = raw
    if mode in ("doc", "both"):
        doc = draw(mutate_doc(manifest))

        def plain(o):  # what JSON has no type for goes in as text
            if isinstance(o, (datetime.date, datetime.datetime, bytes)):
                return str(o)
            raise TypeError(type(o).__name__)

        doc = _json_keys(doc)
        data = json.dumps(doc, default=plain, indent=draw(st.sampled_from([None, 1]))).encode()
    if mode in ("bytes", "both"):
        data = draw(mutate_bytes(data, snippets=(b"\x00", b"\xff", b"\xed\xa0\x80", b"{", b"}", b"[", b"]", b",",
                                                 b":", b'"', b"NaN", b"Infinity", b"-Infinity", b"1e400", b"null",
                                                 b"true", b"\\u0000", b"\\ud800", b"\"schema_version\": 1,",
                                                 b"\"episodes\": [],", b"../", b"/etc/passwd")))
    return data


def _json_keys(o):
    """``o`` with every mapping key as JSON has it (a string)."""
    if isinstance(o, dict):
        return {(k if isinstance(k, str) else str(k)): _json_keys(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_json_keys(v) for v in o]
    return o


# --------------------------------------------------------------------------------------------
# make fuzz: rounds of the suite under the fuzz profile until FUZZ_MINUTES have passed


def fuzz_main(argv: list[str]) -> int:
    import random
    import subprocess

    minutes = float(os.environ.get("FUZZ_MINUTES", "10"))
    end = time.monotonic() + 60.0 * minutes
    env = {**os.environ, "HYPOTHESIS_PROFILE": "fuzz"}
    rounds, t0 = 0, time.monotonic()
    while True:
        rounds += 1
        seed = random.randrange(2**32)
        print(f"make fuzz: round {rounds}, --hypothesis-seed={seed} "
              f"({max(0.0, (end - time.monotonic()) / 60):.1f} min left)", flush=True)
        cmd = [sys.executable, "-m", "pytest", str(ROOT / "tests" / "test_fuzz.py"), "-q", "-x", "-p", "no:cacheprovider",
               f"--hypothesis-seed={seed}", *argv]
        t1 = time.monotonic()
        rc = subprocess.call(cmd, cwd=ROOT, env=env)
        last = time.monotonic() - t1
        if rc != 0:
            print(f"make fuzz: round {rounds} failed (rerun: HYPOTHESIS_PROFILE=fuzz {' '.join(cmd)}); "
                  f"the failing examples are in .hypothesis/ and replay first", flush=True)
            return rc
        if time.monotonic() + last / 2 >= end:  # no round that would end far beyond the time
            print(f"make fuzz: {rounds} round(s) in {(time.monotonic() - t0) / 60:.1f} min, no failure", flush=True)
            return 0


if __name__ == "__main__":
    sys.exit(fuzz_main(sys.argv[1:]))
