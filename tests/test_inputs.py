"""The input boundary (`epgsim.inputs`) and the scenario checks behind it: bad files and bad
meanings give one message naming the file and the field, never a traceback, a hang or a silent
wrong value."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from epgsim.errors import UserError
from epgsim.inputs import MAX_DEPTH, InputError, load_json, load_yaml, read_text
from epgsim.predict.train import load_train_config
from epgsim.scenario import ScenarioError, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
BASE = yaml.safe_load((ROOT / "scenarios" / "us101_onramp.yaml").read_text())


def _errors(tmp_path: Path, text: str | bytes) -> list[str]:
    f = tmp_path / "s.yaml"
    f.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    return e.value.errors


def test_binary_bytes_and_nul_bytes(tmp_path):
    assert _errors(tmp_path, b"\xff\xfename: x\n") == ["(file): not UTF-8 text (byte 0)"]
    assert _errors(tmp_path, "name: a\x00b\n") == ["(file): not text: a NUL byte at character 7"]


def test_too_large_file(tmp_path):
    f = tmp_path / "big.yaml"
    f.write_text("# " + "x" * 100 + "\n")
    with pytest.raises(InputError, match=r"too large \(103 bytes; at most 50\)"):
        read_text(f, max_bytes=50)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_text(tmp_path / "none.yaml")
    with pytest.raises(InputError, match="not a regular file"):
        read_text(tmp_path)


def test_duplicate_keys_name_both_lines(tmp_path):
    assert _errors(tmp_path, "name: a\nseed: 1\nseed: 2\nbackend: sumo\n") == [
        "(file): YAML error at line 3, column 1: duplicate key 'seed' (also at line 2)"]
    nested = "name: a\nbackend: sumo\nego:\n  lane: 1\n  lane: 3\n"
    assert _errors(tmp_path, nested) == ["(file): YAML error at line 5, column 3: duplicate key 'lane' (also at line 4)"]


def test_deep_nesting_is_bounded(tmp_path):
    ok = "a: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1) + "\n"  # the mapping is the first level
    assert load_yaml_text(tmp_path, ok) == {"a": _nested(MAX_DEPTH - 2)}
    too_deep = "a: " + "[" * MAX_DEPTH + "]" * MAX_DEPTH + "\n"
    at = f"(file): YAML error at line 1, column {3 + MAX_DEPTH}: nested deeper than {MAX_DEPTH} levels"
    assert _errors(tmp_path, too_deep) == [at]
    # far past Python's recursion limit: the same message, no RecursionError
    assert _errors(tmp_path, "a: " + "[" * 5000 + "]" * 5000 + "\n") == [at]


def _nested(n: int) -> list:
    out: list = []
    for _ in range(n):
        out = [out]
    return out


def load_yaml_text(tmp_path: Path, text: str):
    f = tmp_path / "t.yaml"
    f.write_text(text)
    return load_yaml(f)


def test_alias_bomb_is_refused_quickly_without_printing_its_value(tmp_path):
    levels = ["a: &a [" + ",".join(['"lol"'] * 9) + "]"]
    for i, name in enumerate("bcdefghi"):
        prev = "abcdefghi"[i]
        levels.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    text = "\n".join(levels) + "\ngeneration:\n  imperfection_range: *i\n"
    assert len(text) < 2500  # 9^9 strings once expanded
    t0 = time.perf_counter()
    errs = _errors(tmp_path, text)
    assert time.perf_counter() - t0 < 5.0
    assert errs == ["(file): YAML error: more than 100,000 values once its aliases are expanded"]
    many = "a: &a 1\nb: [" + ", ".join(["*a"] * 101) + "]\n"
    assert _errors(tmp_path, many) == ["(file): YAML error at line 2, column 405: more than 100 aliases"]


def test_strict_types(tmp_path):
    def errs(**changes):
        with pytest.raises(ScenarioError) as e:
            parse_scenario({**BASE, **changes})
        return e.value.errors

    assert errs(road={**BASE["road"], "lanes": True}) == ["road.lanes: input should be a valid integer"]
    assert errs(seed="5") == ["seed: input should be a valid integer"]
    assert errs(seed=3.0) == ["seed: input should be a valid integer"]
    assert errs(duration_s=True) == ["duration_s: input should be a valid number"]
    # an int where a float is meant, and a list for a pair, are fine
    s = parse_scenario({**BASE, "duration_s": 30, "generation": {"imperfection_range": [0.2, 0.7]}})
    assert s.duration_s == 30.0 and s.generation.imperfection_range == (0.2, 0.7)


@pytest.mark.parametrize("name", ["../escaped", "a/b", "a\x00b", ".hidden", "x" * 81, "with space"])
def test_unsafe_names_are_refused(name):
    with pytest.raises(ScenarioError) as e:
        parse_scenario({**BASE, "name": name})
    assert len(e.value.errors) == 1 and e.value.errors[0].startswith("name: ")


def test_plans_do_what_their_kind_says():
    def errs(plans):
        with pytest.raises(ScenarioError) as e:
            parse_scenario({**BASE, "plans": plans})
        return e.value.errors

    keep = {"name": "keep", "kind": "keep"}
    assert errs([{**keep, "accel_mps2": 3.5}]) == [
        "plans[0].accel_mps2: 3.5 m/s^2 contradicts kind 'keep', which holds its speed (leave it unset or 0)"]
    assert errs([keep, {"name": "a", "kind": "accelerate", "accel_mps2": -4.0}]) == [
        "plans[1].accel_mps2: -4 m/s^2 contradicts kind 'accelerate': must be positive"]
    assert errs([keep, {"name": "d", "kind": "decelerate_left", "accel_mps2": 2.0}]) == [
        "plans[1].accel_mps2: 2 m/s^2 contradicts kind 'decelerate_left': must be negative"]
    assert errs([{"name": "d", "kind": "decelerate"}]) == [
        "plans: the plan library needs a plan named 'keep' (the reference of every plan effect)"]
    parse_scenario({**BASE, "plans": [keep, {"name": "d", "kind": "decelerate", "accel_mps2": -3.0}]})
    # a user planner proposes its own plans: the library's list may lack keep
    parse_scenario({**BASE, "planner": "planners.library:X", "plans": [{"name": "d", "kind": "decelerate"}]})


def test_bottleneck_must_end_on_the_road():
    road = {**BASE["road"], "length_m": 2000.0, "bottleneck": {"start_x_m": 1900.0, "length_m": 200.0}}
    with pytest.raises(ScenarioError) as e:
        parse_scenario({**BASE, "road": road})
    assert e.value.errors == ["road.bottleneck.length_m: the slow zone ends at 2100 m, beyond the road's end at 2000 m"]


def test_training_config_through_the_boundary(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("epochs: 2\nepochs: 3\n")
    with pytest.raises(InputError, match="duplicate key 'epochs'"):
        load_train_config(str(f))
    f.write_bytes(b"\x89PNG\r\n")
    with pytest.raises(InputError, match="not UTF-8 text"):
        load_train_config(str(f))
    f.write_text("epochs: true\n")
    with pytest.raises(UserError, match="epochs: input should be a valid integer"):
        load_train_config(str(f))
    assert load_train_config(None, epochs=2).epochs == 2


def test_json_boundary(tmp_path):
    f = tmp_path / "m.json"
    f.write_text('{"a": 1, "a": 2}')
    with pytest.raises(InputError, match="duplicate key 'a'"):
        load_json(f)
    f.write_text('{"a": NaN}')
    with pytest.raises(InputError, match="not standard JSON: NaN"):
        load_json(f)
    f.write_text("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))
    with pytest.raises(InputError, match="nested deeper"):
        load_json(f)
    f.write_text('{"a": [1, 2.5, "x"]}')
    assert load_json(f) == {"a": [1, 2.5, "x"]}


def test_yaml_loads_what_safe_load_loads():
    for f in sorted((ROOT / "scenarios").glob("*.yaml")) + sorted((ROOT / "configs").glob("*.yaml")):
        assert load_yaml(f) == yaml.safe_load(f.read_text()), f


def _validate(*files) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "epgsim.cli", "validate", *map(str, files)], capture_output=True,
                          text=True, cwd=ROOT)


@pytest.mark.slow
def test_validate_checks_the_planner_and_the_checkpoint(tmp_path):
    planner = tmp_path / "p.yaml"
    planner.write_text(yaml.safe_dump({**BASE, "planner": "nosuchmodule:Planner"}))
    ckpt = tmp_path / "c.yaml"
    ckpt.write_text(yaml.safe_dump({**BASE, "predictor": {"checkpoint": str(tmp_path / "missing.pt")}}))
    out = _validate(planner, ckpt, ROOT / "scenarios" / "us101_onramp.yaml")
    assert out.returncode == 2 and "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"{planner}: planner: cannot import module 'nosuchmodule'")
    assert lines[1] == f"{ckpt}: predictor.checkpoint: {tmp_path / 'missing.pt'}: no such checkpoint file"
    assert out.stdout.strip() == f"{ROOT / 'scenarios' / 'us101_onramp.yaml'}: ok"


def test_validate_gives_one_message_for_a_binary_file(tmp_path):
    f = tmp_path / "b.yaml"
    f.write_bytes(bytes(range(256)))
    out = _validate(f)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip() == f"{f}: (file): not UTF-8 text (byte 128)"


@pytest.mark.parametrize("args", [["run", "scenarios/us101_onramp.yaml", "--seconds", "nan"],
                                  ["compare", "scenarios/us101_onramp.yaml", "--at", "nan"],
                                  ["simulate", "scenarios/us101_onramp.yaml", "--seconds", "inf"],
                                  ["seeds", "scenarios/us101_onramp.yaml", "--seeds", "1", "--out", "/tmp/x",
                                   "--seconds", "-nan"]])
def test_non_finite_options_are_refused(args):
    out = subprocess.run([sys.executable, "-m", "epgsim.cli", *args], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "Invalid value for '--" in out.stderr and ("finite" in out.stderr or "range" in out.stderr)


def test_json_outputs_are_standard_json(tmp_path):
    import math

    from epgsim.atomic import write_json
    from epgsim.predict.tables import read_report

    f = write_json(tmp_path / "o.json", {"a": math.nan, "b": [math.inf, 1.5], "c": {"d": -math.inf, "e": 2}})
    assert "NaN" not in f.read_text() and "Infinity" not in f.read_text()
    assert load_json(f) == {"a": None, "b": [None, 1.5], "c": {"d": None, "e": 2}}  # the strict reader
    back = read_report(f)
    assert math.isnan(back["a"]) and math.isnan(back["b"][0]) and back["b"][1] == 1.5 and back["c"]["e"] == 2


def test_output_paths_are_checked_before_any_work(tmp_path):
    from epgsim.atomic import check_writable_dir, check_writable_file

    a_file = tmp_path / "afile"
    a_file.write_text("x")
    assert check_writable_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # nothing created
    with pytest.raises(UserError, match="exists and is not a directory"):
        check_writable_dir(a_file)
    with pytest.raises(UserError, match="is a file, not a directory"):
        check_writable_dir(a_file / "sub")
    with pytest.raises(UserError, match="is a directory, not a file"):
        check_writable_file(tmp_path)
    with pytest.raises(UserError, match=r"p.json: cannot be written"):
        check_writable_file(a_file / "p.json")


@pytest.mark.parametrize("args", [["run", "scenarios/us101_onramp.yaml", "--out", "{f}/sub"],
                                  ["compare", "scenarios/us101_onramp.yaml", "--at", "5", "--out", "{f}/x"],
                                  ["generate", "scenarios/us101_onramp.yaml", "--out", "{f}/d"],
                                  ["bench", "predict", "--json", "{f}/p.json"]])
def test_commands_refuse_an_output_under_a_file_at_once(tmp_path, args):
    f = tmp_path / "afile"
    f.write_text("x")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "epgsim.cli", *[a.format(f=f) for a in args]], capture_output=True,
                         text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr and str(f) in out.stderr
    assert time.perf_counter() - t0 < 30  # before the simulation or the measurement
    assert f.read_text() == "x"


def _checkpoint_payload(tmp_path, **changes):
    import torch

    from epgsim.predict import checkpoint as ck

    payload = torch.load(ck.resolve("default"), weights_only=True)
    for key, value in changes.items():
        payload[key] = value
    f = tmp_path / "c.pt"
    torch.save(payload, f)
    return f


def test_a_checkpoint_asking_for_a_huge_model_is_refused_before_allocating(tmp_path):
    import torch

    from epgsim.predict import checkpoint as ck

    cfg = dict(torch.load(ck.resolve("default"), weights_only=True)["config"])
    f = _checkpoint_payload(tmp_path, config={**cfg, "hidden": 60000})
    t0 = time.perf_counter()
    with pytest.raises(ck.CheckpointError, match=r"hidden must be an int in \[1, 512\], got 60000"):
        ck.load(f)
    assert time.perf_counter() - t0 < 10


@pytest.mark.parametrize("value", [float("nan"), 1e30])
def test_a_checkpoint_with_damaged_weights_is_refused(tmp_path, value):
    import torch

    from epgsim.predict import checkpoint as ck

    state = dict(torch.load(ck.resolve("default"), weights_only=True)["state_dict"])
    name = next(k for k, v in state.items() if v.is_floating_point())
    state[name] = state[name].clone().fill_(value)
    with pytest.raises(ck.CheckpointError, match=f"not finite or beyond .*{name}"):
        ck.load(_checkpoint_payload(tmp_path, state_dict=state))


def test_a_predictor_that_returns_nan_says_so():
    import numpy as np

    from epgsim.predict.base import _finite

    assert _finite(np.zeros((2, 3))).shape == (2, 3)
    with pytest.raises(FloatingPointError, match="not finite"):
        _finite(np.array([0.0, np.nan]))


def test_an_ego_past_the_road_end_is_reported():
    from epgsim.closedloop.report import road_end_warning
    from epgsim.evaluate.safety import first_time_beyond

    assert first_time_beyond([90.0, 99.0, 100.0, 101.0, 150.0], [0.0, 0.2, 0.4, 0.6, 0.8], 100.0) == 0.6
    assert first_time_beyond([90.0, 95.0], [0.0, 0.2], 100.0) is None
    assert road_end_warning({"keep": None, "cv": None}, 2000.0) is None
    w = road_end_warning({"keep": 12.4, "cv": None, "oracle": 15.0}, 2000.0)
    assert w.startswith("warning: the ego drove past the road's end (2000 m) at t = 12.4 s (keep, oracle)")


@pytest.mark.slow
def test_simulate_says_when_the_ego_leaves_the_road_and_a_fast_ego_is_refused(tmp_path):
    """An ego 110 m before the road's end at the road's 20 m/s limit departs, and the run says
    when it leaves the road; at 25 m/s, above the limit, validation refuses it, naming the field."""
    road = {**BASE["road"], "speed_limit_mps": 20.0}
    f = tmp_path / "end.yaml"

    def simulate(speed_mps: float):
        f.write_text(yaml.safe_dump({**BASE, "name": "end", "duration_s": 8, "road": road,
                                     "traffic": {**BASE["traffic"], "warmup_s": 10, "preset": "free"},
                                     "ego": {**BASE["ego"], "start_x_m": road["length_m"] - 110, "speed_mps": speed_mps}}))
        return subprocess.run([sys.executable, "-m", "epgsim.cli", "simulate", str(f), "--out", str(tmp_path / "o")],
                              capture_output=True, text=True, cwd=ROOT, timeout=300)

    out = simulate(20.0)
    assert out.returncode == 0, out.stderr
    assert "warning: the ego drove past the road's end" in out.stderr and "Traceback" not in out.stderr
    out = simulate(25.0)
    assert out.returncode == 2 and "ego.speed_mps: 25 m/s is above the road's speed limit" in out.stderr
    assert "Traceback" not in out.stderr


def _ngsim(path: Path, vehicles: int, frames: int) -> Path:
    import csv

    cols = ("Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_length,v_Width,"
            "v_Class,v_Vel,v_Acc,Lane_ID,Preceding,Following,Space_Headway,Time_Headway").split(",")
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for v in range(vehicles):
            for j in range(frames):
                w.writerow([v + 1, j + 1, frames, 1000 + 100 * j, 6.0 + 12 * v, 100 + 5 * j + 30 * v, 0, 0, 15.0, 6.0,
                            2, 50.0, 0, 1 + v, 0, 0, 0, 0])
    return path


@pytest.mark.slow
def test_data_with_nothing_to_learn_or_compare_is_one_message(tmp_path):
    one = _ngsim(tmp_path / "one.csv", 1, 100)  # a vehicle alone: windows, but no neighbour
    short = _ngsim(tmp_path / "short.csv", 3, 30)  # 3 s: no full window
    cases = [(["train", "--data", str(one), "--out", str(tmp_path / "m.pt"), "--epochs", "1"],
              f"{one}: no neighbour with a future in the 10 training windows"),
             (["eval", "--data", str(one)], f"{one}: no neighbour with a future in its 10 windows"),
             (["realism", str(one), "--reference", str(short), "--out", str(tmp_path / "r")],
              f"{short}: no full window")]
    for args, message in cases:
        out = subprocess.run([sys.executable, "-m", "epgsim.cli", *args], capture_output=True, text=True, cwd=ROOT,
                             timeout=300)
        assert out.returncode == 2 and "Traceback" not in out.stderr, (args, out.stderr[-500:])
        assert out.stderr.strip().startswith(f"error: {message}"), (args, out.stderr)
    assert not (tmp_path / "m.pt").exists() and not (tmp_path / "r").exists()


def test_an_interrupted_command_leaves_its_folder_marked_incomplete(tmp_path):
    from epgsim.atomic import INCOMPLETE_NAME, incomplete_until_done

    with incomplete_until_done(tmp_path / "ok", "epgsim run x.yaml"):
        assert (tmp_path / "ok" / INCOMPLETE_NAME).read_text().startswith("epgsim run x.yaml\nstarted ")
    assert not (tmp_path / "ok" / INCOMPLETE_NAME).exists()
    with pytest.raises(KeyboardInterrupt):
        with incomplete_until_done(tmp_path / "cut", "epgsim seeds x.yaml --seeds 1,2"):
            raise KeyboardInterrupt
    assert (tmp_path / "cut" / INCOMPLETE_NAME).read_text().startswith("epgsim seeds x.yaml --seeds 1,2\n")


@pytest.mark.parametrize("text, message", [
    ("seed: 2020-02-30\n", "(file): YAML error: a value that cannot be read (ValueError: day is out of range for month)"),
    ("seed: !!int 0.1\n", "(file): YAML error: a value that cannot be read (ValueError: invalid literal for int() "
                          "with base 8: '0.1')"),
    ("seed: " + "9" * 5000 + "\n", "(file): YAML error: a value that cannot be read (ValueError: Exceeds the limit "
                                   "(4300 digits) for integer string conversion: value has 5000 digits; use "
                                   "sys.set_int_max_str_digits() to increase the limit)"),
    ("name: a\x01\n", "(file): YAML error: character '\\x01' at position 7 is not allowed in YAML"),
])
def test_yaml_values_that_cannot_be_read_are_one_message(tmp_path, text, message):
    assert _errors(tmp_path, text) == [message]


def test_keys_json_has_no_type_for_and_keys_with_line_breaks(tmp_path):
    assert _errors(tmp_path, yaml.safe_dump({**BASE, "name": "k"}) + "2020-01-01: 1\n") == ["2020-01-01: unknown key"]
    assert _errors(tmp_path, yaml.safe_dump({**BASE, "name": "k"}) + '"x\\ny": 1\n') == ["'x\\ny': unknown key"]


def test_training_config_bounds(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text(f"seed: {2**64}\n")
    with pytest.raises(UserError, match=r"seed: input should be less than or equal to 2147483647"):
        load_train_config(str(f))


def test_ngsim_values_beyond_any_recording_are_named(tmp_path):
    from epgsim.data.ngsim import NgsimFormatError, read_ngsim_file

    for column, value in (("Vehicle_ID", "1e20"), ("Lane_ID", "40000"), ("Local_Y", "1e300")):
        f = _ngsim(tmp_path / "n.csv", 2, 50)
        lines = f.read_text().splitlines()
        header = lines[0].split(",")
        row = lines[5].split(",")
        row[header.index(column)] = value
        lines[5] = ",".join(row)
        f.write_text("\n".join(lines) + "\n")
        with pytest.raises(NgsimFormatError, match=rf"n.csv: line 6, column {column}: '{value}' is outside"):
            read_ngsim_file(f)
