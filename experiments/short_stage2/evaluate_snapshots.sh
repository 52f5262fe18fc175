#!/usr/bin/env bash
# The measurements of plan.txt for one run of snapshots (2026-12-17): evaluate_snapshots.sh DIR
# STEM "STEPS": data/models/STEM.stepNNNNNN.pt for every step of STEPS but the last, which is the
# run's own checkpoint data/models/STEM.pt, each named sNNN. `epgsim eval` on the v3 test set and
# the US-101 test half beside the default, every snapshot judged at the default's own states of
# seeds 101-105 (`epgsim seeds --predictor`), then judge.py. EXTRA_PREDICTORS (optional) adds
# more --predictor options to the closed-loop run. "The default" here is the shipped checkpoint
# of the time, the pair-library default: to reproduce these files after the adoption of commit 9a3f73a, put it back
# first (git show 3ae7592:epgsim/checkpoints/default.pt > epgsim/checkpoints/default.pt).
set -euo pipefail
E=.venv/bin/epgsim; M=data/models; D=$1; STEM=$2; STEPS=($3); LAST=${STEPS[-1]}
CK=(); P=()
for s in "${STEPS[@]}"; do
  n=$(printf 's%03d' $s); f=$M/$STEM.step$(printf '%06d' $s).pt; [ $s = $LAST ] && f=$M/$STEM.pt
  CK+=(--checkpoint $n=$f); P+=(--predictor $n=$f)
done
for X in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${X#*:} "${CK[@]}" --checkpoint epg_mgcn=default --json $D/eval_${X%%:*}.json
done
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out $D/same_states "${P[@]}" ${EXTRA_PREDICTORS:-}
rm $D/same_states/seed-*/decisions.csv
.venv/bin/python experiments/short_stage2/judge.py $D $STEM $LAST > $D/outcome.txt
