#!/usr/bin/env bash
# Paired wall-time comparison of `epgsim run` between an older commit and the working tree, on
# one host: fresh runs alternating old, new, old, new, ... (this host's speed drifts, so only
# runs taken side by side compare). Wrote results/bench/run_ab_2026-12-14_9aa903f.json with
#   experiments/speed/run_ab.sh d397ee1 3 results/bench/run_ab_2026-12-14_9aa903f.json
# Needs /usr/bin/time and the project's .venv.
set -euo pipefail
OLD=${1:?old commit}; N=${2:-3}; OUT=${3:-results/bench/run_ab.json}
ROOT=$(pwd); PY=$ROOT/.venv/bin/python
WT=$(mktemp -d /tmp/epgsim-ab-XXXX); LOG=$(mktemp /tmp/epgsim-ab-log-XXXX)
git worktree add -f "$WT" "$OLD" > /dev/null
trap 'git -C "$ROOT" worktree remove --force "$WT"; rm -f "$LOG"' EXIT
for i in $(seq "$N"); do
  for code in old new; do
    dir=$ROOT; [ $code = old ] && dir=$WT
    (cd "$dir" && PYTHONPATH=$dir /usr/bin/time -f "$code %e %U %S" "$PY" -m epgsim.cli run \
      scenarios/us101_onramp.yaml --out "$(mktemp -d /tmp/epgsim-ab-run-XXXX)" > /dev/null 2>> "$LOG")
  done
done
"$PY" - "$LOG" "$OLD" "$OUT" <<'PY'
import json, statistics, sys
log, old, out = sys.argv[1:]
runs = [{"code": c, "wall_s": float(w), "cpu_s": round(float(u) + float(s), 2)}
        for c, w, u, s in (line.split()[-4:] for line in open(log) if line.split()[:1] in (["old"], ["new"]))]
d = {"what": "paired fresh runs of `epgsim run scenarios/us101_onramp.yaml`, alternating old and new code "
             "on the same host, /usr/bin/time (wall; user+sys CPU of the process and its workers)",
     "old": f"commit {old}", "new": "the working tree", "runs": runs}
for c in ("old", "new"):
    d[f"median_wall_s_{c}"] = statistics.median(r["wall_s"] for r in runs if r["code"] == c)
    d[f"median_cpu_s_{c}"] = statistics.median(r["cpu_s"] for r in runs if r["code"] == c)
pairs = zip([r for r in runs if r["code"] == "old"], [r for r in runs if r["code"] == "new"])
d["paired_wall_ratio_new_over_old"] = [round(n["wall_s"] / o["wall_s"], 3) for o, n in pairs]
d["median_paired_wall_ratio"] = statistics.median(d["paired_wall_ratio_new_over_old"])
json.dump(d, open(out, "w"), indent=1)
print(json.dumps({k: v for k, v in d.items() if k != "runs"}, indent=1))
PY
