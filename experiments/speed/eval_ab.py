"""`predict_all` (the core of `epgsim eval`) of this tree against that of a git revision, on the same
windows and checkpoint, alternating fresh timings (after one warm-up call each): the seconds of
each run, their medians, and the largest difference between the two versions' errors.

    .venv/bin/python experiments/speed/eval_ab.py d0d86aa data/test_us101_v3 3 results/bench/eval_ab_2026-12-17.json
"""

import importlib.util
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from epgsim.data.dataset import open_windows
from epgsim.predict import evaluation as new
from epgsim.predict import checkpoint as ck


def module_at(rev: str):
    src = subprocess.run(["git", "show", f"{rev}:epgsim/evaluate/prediction.py"], check=True,
                         capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "prediction_old.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("prediction_old", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(rev: str, data: str, repeats: int, out: str) -> None:
    torch.set_num_threads(2)
    old = module_at(rev)
    windows = open_windows(data)
    model, _, _ = ck.load(ck.resolve("default"))
    versions = {"old": old, "new": new}
    errs, secs = {}, {k: [] for k in versions}
    for name, mod in versions.items():  # warm-up, and the errors to compare
        e, valid, *_ = mod.predict_all({"m": mod.torch_predictor(model)}, windows)
        errs[name] = (e["m"], valid)
    for r in range(repeats):
        for name in (("old", "new") if r % 2 == 0 else ("new", "old")):
            mod = versions[name]
            t = time.perf_counter()
            mod.predict_all({"m": mod.torch_predictor(model)}, windows)
            secs[name].append(round(time.perf_counter() - t, 2))
    (eo, vo), (en, vn) = errs["old"], errs["new"]
    assert (vo == vn).all()
    rep = {"rev": rev, "data": data, "windows": len(windows), "seconds": secs,
           "median_s": {k: statistics.median(v) for k, v in secs.items()},
           "paired_ratio_new_over_old": [round(n / o, 3) for n, o in zip(secs["new"], secs["old"])],
           "max_abs_error_difference_m": float(np.abs(eo[vo] - en[vn]).max())}
    Path(out).write_text(json.dumps(rep, indent=2) + "\n")
    print(json.dumps(rep, indent=2))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4])
