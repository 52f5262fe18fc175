#!/usr/bin/env bash
# The 2026-12-17 probe (docs/experiments.md, "Speed of `epgsim run` and of training"): fresh runs of the default
# scenario, alternating the tree at REV unchanged ("base") and with gc_disable.patch ("gc"),
# under /usr/bin/time (wall s, user s, sys s, minor page faults). times.txt: its first two pairs
# (the third was aborted), run at commit 0957cb5.
#   experiments/speed/gc_probe/run.sh 0957cb5 3 > results/bench/gc_probe/times.txt
set -euo pipefail
REV=${1:?commit}; N=${2:-3}; ROOT=$(pwd); PY=$ROOT/.venv/bin/python; HERE=$ROOT/results/bench/gc_probe
B=$(mktemp -d /tmp/gcprobe-base-XXXX); G=$(mktemp -d /tmp/gcprobe-gc-XXXX)
git worktree add -f "$B" "$REV" > /dev/null; git worktree add -f "$G" "$REV" > /dev/null
trap 'git -C "$ROOT" worktree remove --force "$B"; git -C "$ROOT" worktree remove --force "$G"' EXIT
(cd "$G" && patch -p1 -s < "$HERE/gc_disable.patch")
for i in $(seq "$N"); do
  for code in base gc; do
    dir=$B; [ $code = gc ] && dir=$G
    (cd "$dir" && PYTHONPATH=$dir /usr/bin/time -f "$code $i %e %U %S %R" "$PY" -m epgsim.cli run \
      scenarios/us101_onramp.yaml --out "$(mktemp -d /tmp/gcprobe-run-XXXX)" > /dev/null) 2>&1 | tail -1
  done
done
