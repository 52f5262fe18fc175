#!/usr/bin/env bash
# Paired `epgsim bench predict` runs on one host, alternating: the previous default checkpoint
# with the working tree's code, the shipped default with an older commit's code, and the shipped
# default with the working tree's code (this host's speed drifts: only runs taken side by side
# compare). 2026-12-17 (its note: the working tree then held a decoder change, taken back):
#   experiments/speed/predict_ab.sh 3ae7592 data/models/default_pair_lib.pt 3 results/bench/predict_ab_2026-12-17.json
set -euo pipefail
OLD=${1:?old commit}; PREV=${2:?previous checkpoint}; N=${3:-3}; OUT=${4:-results/bench/predict_ab.json}
ROOT=$(pwd); PY=$ROOT/.venv/bin/python
WT=$(mktemp -d /tmp/epgsim-pab-XXXX); RES=$(mktemp -d /tmp/epgsim-pab-res-XXXX)
git worktree add -f "$WT" "$OLD" > /dev/null
trap 'git -C "$ROOT" worktree remove --force "$WT"' EXIT
for i in $(seq "$N"); do
  for run in prev_ckpt old_code new_code; do
    dir=$ROOT; ck=$ROOT/epgsim/checkpoints/default.pt; [ $run = old_code ] && dir=$WT; [ $run = prev_ckpt ] && ck=$ROOT/$PREV
    (cd "$dir" && PYTHONPATH=$dir "$PY" -m epgsim.cli bench predict --checkpoint "$ck" --json "$RES/$run-$i.json" > /dev/null)
  done
done
"$PY" - "$RES" "$OLD" "$PREV" "$N" "$OUT" <<'PY'
import json, statistics, sys
res, old, prev, n, out = sys.argv[1:]
runs = {r: [json.load(open(f"{res}/{r}-{i}.json"))["ms"] for i in range(1, int(n) + 1)]
        for r in ("prev_ckpt", "old_code", "new_code")}
d = {"what": "paired `epgsim bench predict` runs, alternating, on one host: ms per call (each run's own median)",
     "prev_ckpt": f"{prev} with the working tree's code", "old_code": f"the shipped default with commit {old}'s code",
     "new_code": "the shipped default with the working tree's code", "runs": runs}
for r, ms in runs.items():
    d[f"median_{r}_ms_30_5"] = statistics.median(m["30"]["5"] for m in ms)
    d[f"median_{r}_k5_over_k1_30"] = statistics.median(m["30"]["5"] / m["30"]["1"] for m in ms)
d["paired_ratio_new_over_old_code_30_5"] = [round(b["30"]["5"] / a["30"]["5"], 3)
                                             for a, b in zip(runs["old_code"], runs["new_code"])]
json.dump(d, open(out, "w"), indent=1)
print(json.dumps({k: v for k, v in d.items() if k != "runs"}, indent=1))
PY
