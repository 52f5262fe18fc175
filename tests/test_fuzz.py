"""Fuzzing the input boundary with hypothesis: mutations of the shipped scenarios, training
configs, a generated manifest and its shards, and NGSIM CSV files (types, values, structure,
bytes) through validate / simulate / eval / train on tiny budgets.

The property: a call returns a sane value, or raises the module's user-facing error
(`ScenarioError`, a `UserError`, `NgsimFormatError`) whose message starts with the file's path;
on the command line, exit 0 with sane outputs or exit 2 with one message naming the file. Never a
traceback, a hang (a time bound per call) or an allocation beyond a bound (RLIMIT_AS on the CLI
processes).

Two layers: in-process property tests (most examples), and CLI tests (`slow`: a subprocess each).
Budgets: tests/fuzz_support.py (HYPOTHESIS_PROFILE ci for `make test`, fuzz for `make fuzz`).
Bugs found and not fixed yet are listed in `fuzz_support.KNOWN_FINDINGS`: their examples are
rejected rather than failed until the entry is deleted.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fuzz_support import (
    Corpus,
    csv_bytes,
    examples,
    findings,
    known_in_traceback,
    mutated_manifest,
    mutated_ngsim,
    mutated_yaml,
    real_ngsim_rows,
    scenario_files,
    synthetic_ngsim_rows,
    time_bound,
    train_config_files,
    yaml_corpus,
)
from hypothesis import event, given, reject
from hypothesis import strategies as st

from epgsim.errors import UserError
from epgsim.scenario import ScenarioError

#: the bound on one in-process call [s]: the inputs are a few kilobytes
CALL_S = 20.0
#: the bound on one CLI process: time [s] and address space [bytes]. Address space, not memory
#: used: `epgsim train` with `threads: 256` (allowed) reserves a stack and a malloc arena per
#: thread, and libgomp aborts at 4 GiB though it uses under 0.5 GiB; 8 GiB holds it
CLI_S = 120.0
CLI_AS_BYTES = 8 << 30


# --------------------------------------------------------------------------------------------
# fixtures (module-scoped: hypothesis runs many examples per test)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@contextlib.contextmanager
def example_dir(work: Path):
    d = Path(tempfile.mkdtemp(dir=work))
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture(scope="module")
def scenario_corpus():
    return yaml_corpus(scenario_files())


@pytest.fixture(scope="module")
def train_corpus():
    files = train_config_files()
    assert files, "no training configs under configs/"
    return yaml_corpus(files)


@pytest.fixture(scope="module")
def ngsim_bases():
    bases = Corpus([synthetic_ngsim_rows()])
    real = real_ngsim_rows()
    if real is not None:
        bases.append(real)
    return bases


@pytest.fixture(scope="module")
def ngsim_csv(work) -> Path:
    """A small valid NGSIM file (about 25 windows): the training data of the train tests."""
    p = work / "train_data.csv"
    p.write_bytes(csv_bytes(synthetic_ngsim_rows()))
    return p


@pytest.fixture(scope="module")
def dataset(work) -> Path:
    """A small generated dataset (3 episodes of fake windows): manifest.json + shards/."""
    from test_generate import SCENARIO, fake_episode

    from epgsim.data.generate import generate

    out = work / "dataset"
    generate(SCENARIO, "scenarios/fake.yaml", out, 3, 11, episode_fn=fake_episode, progress=False)
    return out


@pytest.fixture(scope="module")
def default_predictor():
    """The shipped checkpoint as an eval predictor (`torch_predictor`)."""
    from epgsim.predict import checkpoint as ck
    from epgsim.predict.evaluation import torch_predictor

    model, _cfg, _extra = ck.load(ck.resolve("default"))
    return torch_predictor(model)


# --------------------------------------------------------------------------------------------
# the property, in process


def outcome(fn, expected: type[BaseException] | tuple, prefixes: list[str], what: str):
    """``fn()``'s value, or None where it raised ``expected`` with every line of its message
    starting with one of ``prefixes`` (the file's path). Any other exception propagates: a
    finding (the test's `findings` rejects the known ones)."""
    try:
        with time_bound(CALL_S, what):
            value = fn()
        event(f"{what}: returned")
        return value
    except expected as e:
        event(f"{what}: {type(e).__name__}")
        msg = str(e)
        lines = msg.split("\n")  # line ends as a terminal shows them (not str.splitlines's \x1e, \x85 ...)
        bad = [ln for ln in lines if not any(ln.startswith(p) for p in prefixes)]
        assert not bad, f"{what}: {type(e).__name__} lines that do not start with {prefixes}: {bad}"
        return None
    # anything else propagates: a finding (`findings` around the test rejects the known ones)


def _floats(obj, path=""):
    """(path, value) of every float in a JSON-like structure."""
    if isinstance(obj, float):
        yield path, obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _floats(v, f"{path}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _floats(v, f"{path}[{i}]")


def assert_finite(obj, what: str, allow: tuple[str, ...] = ()) -> None:
    bad = [(p, v) for p, v in _floats(obj) if not math.isfinite(v) and not p.endswith(allow)]
    assert not bad, f"{what}: values not finite: {bad[:5]}"


def assert_windows_sane(windows, what: str) -> None:
    for w in windows:
        for name in ("history", "future", "ego_plan", "size", "origin"):
            a = np.asarray(getattr(w, name), float)
            assert np.isfinite(a).all(), f"{what}: window {w.scene_id}/{w.t_s}: {name} not finite"
        assert math.isfinite(w.t_s) and math.isfinite(w.heading_rad), f"{what}: window time or heading not finite"
        assert w.history.shape[0] == w.n_agents >= 1, f"{what}: window with no agents"


def write(d: Path, name: str, data: bytes) -> Path:
    p = d / name
    p.write_bytes(data)
    return p


# --------------------------------------------------------------------------------------------
# scenarios


@examples(ci=100)
@given(data=st.data())
def test_scenario_mutations_load_or_one_error(data, work, scenario_corpus):
    from epgsim.scenario import load_scenario, parse_scenario

    raw = data.draw(mutated_yaml(scenario_corpus, mild=None), label="file")
    with findings(), example_dir(work) as d:
        p = write(d, "scenario.yaml", raw)
        s = outcome(lambda: load_scenario(p), ScenarioError, [f"{p}: "], "load_scenario")
        if s is None:
            return
        dumped = s.model_dump(mode="json")
        assert_finite(dumped, "scenario")
        again = parse_scenario(dumped, p)  # a valid scenario re-validates to itself
        assert again.model_dump(mode="json") == dumped and again.content_hash() == s.content_hash()


# --------------------------------------------------------------------------------------------
# training configs


@examples(ci=100)
@given(data=st.data())
def test_train_config_mutations_load_or_one_error(data, work, train_corpus):
    from epgsim.predict.train import TrainConfig, load_train_config

    raw = data.draw(mutated_yaml(train_corpus, mild=None), label="file")
    with findings(), example_dir(work) as d:
        p = write(d, "config.yaml", raw)
        cfg = outcome(lambda: load_train_config(str(p), epochs=1, max_windows=50), UserError, [f"{p}: "],
                      "load_train_config")
        if cfg is None:
            return
        dumped = cfg.model_dump(mode="json")
        assert_finite(dumped, "training config", allow=("grad_clip",))  # grad_clip: inf is "no clipping"
        assert TrainConfig.model_validate(dumped) == cfg


@contextlib.contextmanager
def torch_state():
    """Restore what `train` sets process-wide (threads, deterministic algorithms, the RNG)."""
    import torch

    threads, det, rng = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled(), torch.get_rng_state()
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(det)
        torch.set_rng_state(rng)


@pytest.mark.slow
@examples(ci=10, fuzz=60)
@given(data=st.data())
def test_training_on_mutated_configs(data, work, train_corpus, ngsim_csv, dataset, ngsim_bases):
    """`train` for one epoch on at most 30 windows: a mutated config on the small NGSIM file or the
    generated dataset, or a shipped config on a mutated NGSIM file."""
    from epgsim.predict import checkpoint as ck
    from epgsim.predict.train import load_train_config, train

    source = data.draw(st.sampled_from(["csv", "dataset", "mutated csv"]), label="data")
    if source == "mutated csv":
        raw = data.draw(st.sampled_from(train_corpus), label="config")[1]
        csv_raw = data.draw(mutated_ngsim(ngsim_bases, mild=True), label="csv")
    else:
        raw = data.draw(mutated_yaml(train_corpus, mild=None), label="config")
    with findings(), example_dir(work) as d:
        p = write(d, "config.yaml", raw)
        path = str({"csv": ngsim_csv, "dataset": dataset}.get(source) or write(d, "scene.csv", csv_raw))
        cfg = outcome(lambda: load_train_config(str(p), epochs=1, max_windows=30), UserError, [f"{p}: "],
                      "load_train_config")
        if cfg is None:
            return
        if cfg.threads > 2:  # the machine's cores; more only slows this test down
            cfg = cfg.model_copy(update={"threads": 2})
        out = d / "model.pt"
        with torch_state():
            meta = outcome(lambda: train(cfg, path, str(out), progress=False, log=lambda s: None), UserError,
                           [f"{p}: ", f"{path}: ", f"{path}/"], "train")
        if meta is None:
            return
        assert math.isfinite(meta["val"]["ade"]), meta["val"]
        ck.load(out)  # the checkpoint written loads


# --------------------------------------------------------------------------------------------
# NGSIM CSV


def _column(raw: bytes, name: str) -> list[str]:
    import csv
    import io

    rows = [r for r in csv.reader(io.StringIO(raw.decode("utf-8"), newline="")) if r and any(f.strip() for f in r)]
    header = [h.strip().lstrip("\ufeff") for h in rows[0]]
    i = header.index(name)
    return [r[i] for r in rows[1:]]


def assert_tracks_sane(tr, raw: bytes) -> None:
    for name in ("t", "xy", "velocity", "heading", "size"):
        assert np.isfinite(np.asarray(getattr(tr, name), float)).all(), f"tracks.{name} not finite"
    assert tr.valid.shape == (tr.n_frames, tr.n_vehicles) and tr.valid.any()
    # every id and lane the tracks hold is one the file has (no silent integer overflow)
    file_ids = {int(float(x)) for x in _column(raw, "Vehicle_ID")}
    assert set(int(i) for i in tr.ids) <= file_ids, f"ids not in the file: {sorted(set(tr.ids) - file_ids)[:5]}"
    file_lanes = {int(float(x)) - 1 for x in _column(raw, "Lane_ID")}
    lanes = set(int(v) for v in np.unique(tr.lane[tr.valid]))
    assert lanes <= file_lanes, f"lanes not in the file: {sorted(lanes - file_lanes)[:5]}"


@examples(ci=100)
@given(data=st.data())
def test_ngsim_mutations_read_or_one_error(data, work, ngsim_bases):
    from epgsim.data.dataset import open_windows
    from epgsim.data.ngsim import NgsimFormatError, read_ngsim_file

    raw = data.draw(mutated_ngsim(ngsim_bases, mild=None), label="file")
    with findings(), example_dir(work) as d:
        p = write(d, "scene.csv", raw)
        tr = outcome(lambda: read_ngsim_file(p), NgsimFormatError, [f"{p}: "], "read_ngsim_file")
        if tr is None:
            return
        assert_tracks_sane(tr, raw)
        windows = outcome(lambda: open_windows(p), UserError, [f"{p}: "], "open_windows")
        assert windows is not None, "read_ngsim_file reads the file, open_windows does not"
        assert_windows_sane(windows, "open_windows")


@pytest.mark.slow
@examples(ci=20, fuzz=150)
@given(data=st.data())
def test_eval_on_mutated_ngsim(data, work, ngsim_bases, default_predictor):
    from epgsim.atomic import write_json
    from epgsim.data.dataset import open_windows
    from epgsim.predict.evaluation import cv_predictor, evaluate, format_table
    from epgsim.predict.train import subsample

    raw = data.draw(mutated_ngsim(ngsim_bases, mild=None), label="file")
    with findings(), example_dir(work) as d:
        p = write(d, "scene.csv", raw)
        windows = outcome(lambda: open_windows(p), UserError, [f"{p}: "], "open_windows")
        if not windows:
            return
        windows = subsample(windows, 50, 0)
        report = outcome(lambda: evaluate({"cv": cv_predictor(), "model": default_predictor}, windows),
                         UserError, [f"{p}: "], "evaluate")
        if report is None:
            return
        format_table(report)
        write_json(d / "report.json", report)
        for name, r in report["models"].items():
            if r["points"]:
                assert math.isfinite(r["ade"]), (name, r["ade"])


# --------------------------------------------------------------------------------------------
# manifests and shards


@st.composite
def mutated_dataset(draw, dataset: Path):
    """(manifest bytes or None, {shard name: bytes}): a mutated manifest, and sometimes a
    truncated or bit-flipped shard."""
    raw = (dataset / "manifest.json").read_bytes()
    manifest = json.loads(raw)
    target = draw(st.sampled_from(["manifest", "manifest", "manifest", "shard", "both"]))
    new_manifest = draw(mutated_manifest(manifest, raw)) if target in ("manifest", "both") else None
    shards = {}
    if target in ("shard", "both"):
        name = draw(st.sampled_from(sorted(q.name for q in (dataset / "shards").glob("*.npz"))))
        b = bytearray((dataset / "shards" / name).read_bytes())
        op = draw(st.sampled_from(["truncate", "flip", "zero", "empty"]))
        if op == "truncate":
            b = b[:draw(st.integers(0, len(b) - 1))]
        elif op == "flip":
            for _ in range(draw(st.integers(1, 8))):
                b[draw(st.integers(0, len(b) - 1))] ^= draw(st.integers(1, 255))
        elif op == "zero":
            i = draw(st.integers(0, len(b) - 1))
            k = draw(st.integers(1, 256))
            b[i:i + k] = bytes(len(b[i:i + k]))
        else:
            b = bytearray()
        shards[name] = bytes(b)
    return new_manifest, shards


@examples(ci=80)
@given(data=st.data())
def test_dataset_mutations_open_or_one_error(data, work, dataset):
    from epgsim.data.dataset import open_windows
    from epgsim.data.generate import load_manifest
    from epgsim.predict.evaluation import cv_predictor, evaluate

    manifest, shards = data.draw(mutated_dataset(dataset), label="dataset")
    with findings(), example_dir(work) as d:
        ds = d / "ds"
        shutil.copytree(dataset, ds)
        if manifest is not None:
            (ds / "manifest.json").write_bytes(manifest)
        for name, b in shards.items():
            (ds / "shards" / name).write_bytes(b)
        prefix = [f"{ds}/", f"{ds}: "]
        m = outcome(lambda: load_manifest(ds), UserError, prefix, "load_manifest")
        windows = outcome(lambda: open_windows(ds), UserError, prefix, "open_windows")
        if m is None:
            assert windows is None, "load_manifest refuses the manifest, open_windows reads it"
        if not windows:
            return
        assert_windows_sane(windows, "open_windows")
        evaluate({"cv": cv_predictor()}, windows)


# --------------------------------------------------------------------------------------------
# the property, on the command line


def _limits():  # in the child, before exec
    resource.setrlimit(resource.RLIMIT_AS, (CLI_AS_BYTES, CLI_AS_BYTES))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def run_cli(args: list[str], cwd: Path, timeout: float = CLI_S) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONFAULTHANDLER": "1"}
    try:
        return subprocess.run([sys.executable, "-m", "epgsim.cli", *args], cwd=cwd, env=env, capture_output=True,
                              text=True, errors="replace", timeout=timeout, preexec_fn=_limits)
    except subprocess.TimeoutExpired:
        pytest.fail(f"epgsim {' '.join(args)}: still running after {timeout:g} s (a hang)")


def check_cli(r: subprocess.CompletedProcess, names: list[str], one_line: bool, prefix: str = "error: ") -> bool:
    """The CLI property; True on exit 0. On exit 2 stderr is one message (one line, or with
    ``one_line`` False one line per error) starting with ``prefix`` and naming one of ``names``."""
    what = f"epgsim {' '.join(r.args[3:])}"
    event(f"{r.args[3]}: exit {r.returncode}")
    if "Traceback" in r.stderr or r.returncode not in (0, 2):
        if known_in_traceback(r.stderr):
            reject()
        if r.returncode < 0 or r.returncode in (137, 134):
            pytest.fail(f"{what}: killed by signal / aborted (rc {r.returncode}): beyond the memory bound "
                        f"({CLI_AS_BYTES >> 30} GiB)?\n{r.stderr[-3000:]}")
        pytest.fail(f"{what}: rc {r.returncode}\n{r.stderr[-3000:]}")
    if r.returncode == 0:
        return True
    lines = [ln for ln in r.stderr.split("\n") if ln.strip()]
    assert lines, f"{what}: exit 2 with nothing on stderr"
    if one_line:
        assert len(lines) == 1, f"{what}: exit 2 with {len(lines)} lines on stderr:\n{r.stderr[-2000:]}"
    assert lines[0].startswith(prefix), f"{what}: {lines[0]!r} does not start with {prefix!r}"
    bad = [ln for ln in lines if not any(n in ln for n in names)]
    assert not bad, f"{what}: lines that name none of {names}: {bad[:3]}"
    return False


@pytest.mark.slow
@examples(ci=8, fuzz=40)
@given(data=st.data())
def test_cli_validate_mutated_scenarios(data, work, scenario_corpus):
    raw = data.draw(mutated_yaml(scenario_corpus, mild=None), label="file")
    with findings(), example_dir(work) as d:
        p = write(d, "scenario.yaml", raw)
        r = run_cli(["validate", str(p)], cwd=d, timeout=60)
        if check_cli(r, [str(p)], one_line=False, prefix=f"{p}: "):
            assert r.stdout.strip() == f"{p}: ok", r.stdout


def _tiny(doc):
    """A scenario document with a short warm-up (simulate runs it for --seconds 1)."""
    if isinstance(doc, dict) and isinstance(doc.get("traffic"), dict):
        w = doc["traffic"].get("warmup_s")
        if isinstance(w, (int, float)) and not isinstance(w, bool) and not (0 <= w <= 3):
            doc["traffic"]["warmup_s"] = 2
    return doc


@pytest.mark.slow
@examples(ci=4, fuzz=15)
@given(data=st.data())
def test_cli_simulate_mutated_scenarios(data, work, scenario_corpus):
    from fuzz_support import dump_yaml, mild_mutate_doc, mutate_doc

    base = [(_tiny(doc), raw) for doc, raw in scenario_corpus]
    doc, _raw = data.draw(st.sampled_from(base), label="base")
    mutate = mild_mutate_doc if data.draw(st.booleans(), label="mild") else mutate_doc
    doc = _tiny(data.draw(mutate(doc), label="mutated"))
    with findings(), example_dir(work) as d:
        p = write(d, "scenario.yaml", dump_yaml(doc).encode())
        out = d / "out"
        r = run_cli(["simulate", str(p), "--seconds", "1", "--out", str(out)], cwd=d)
        if check_cli(r, [str(p), str(out)], one_line=False):
            assert (out / "tracks.csv").is_file() and (out / "summary.json").is_file()
            assert_finite(json.loads((out / "summary.json").read_text()), "summary.json")


@pytest.mark.slow
@examples(ci=4, fuzz=15)
@given(data=st.data())
def test_cli_train_mutated_configs(data, work, train_corpus, ngsim_csv):
    raw = data.draw(mutated_yaml(train_corpus, mild=None), label="file")
    with findings(), example_dir(work) as d:
        p = write(d, "config.yaml", raw)
        out = d / "model.pt"
        r = run_cli(["train", "--data", str(ngsim_csv), "--out", str(out), "--config", str(p), "--epochs", "1",
                     "--max-windows", "50"], cwd=d)
        if check_cli(r, [str(p), str(ngsim_csv)], one_line=False):
            assert out.is_file(), r.stdout


@pytest.mark.slow
@examples(ci=4, fuzz=15)
@given(data=st.data())
def test_cli_eval_mutated_ngsim(data, work, ngsim_bases):
    raw = data.draw(mutated_ngsim(ngsim_bases, mild=None), label="file")
    with findings(), example_dir(work) as d:
        p = write(d, "scene.csv", raw)
        r = run_cli(["eval", "--data", str(p), "--checkpoint", "default", "--max-windows", "50",
                     "--json", str(d / "report.json")], cwd=d)
        if check_cli(r, [str(p)], one_line=True):
            report = json.loads((d / "report.json").read_text())
            assert report["windows"] >= 1


def test_known_findings_are_told_apart(monkeypatch):
    """A known finding matches its exception type, message and place in the traceback only; the
    open ones are well-formed."""
    import re

    import fuzz_support
    from fuzz_support import KNOWN_FINDINGS, known_finding, known_in_traceback

    for key, (types, pattern, _where) in KNOWN_FINDINGS.items():
        assert re.fullmatch(r"F\d+-[a-z0-9-]+", key) and types and pattern, key
        re.compile(types), re.compile(pattern)
    monkeypatch.delenv("FUZZ_KNOWN", raising=False)
    monkeypatch.setattr(fuzz_support, "KNOWN_FINDINGS", {
        "F1-x": ("TypeError", r"keys must be str", ""), "F2-y": ("ValueError|KeyError", r".", "yaml/constructor.py")})
    assert known_finding("ZeroDivisionError", "division by zero") is None
    assert known_finding("TypeError", "keys must be str, int, float, bool or None, not date") == "F1-x"
    assert known_finding("ValueError", "month must be in 1..12", 'File "x/yaml/constructor.py"') == "F2-y"
    assert known_finding("ValueError", "month must be in 1..12", 'File "epgsim/x.py"') is None
    tb = 'Traceback (most recent call last):\n  File "x/yaml/constructor.py", line 1\nValueError: bad\n'
    assert known_in_traceback(tb) == "F2-y"
    monkeypatch.setenv("FUZZ_KNOWN", "1")
    assert known_finding("TypeError", "keys must be str") is None
