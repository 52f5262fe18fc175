#!/usr/bin/env bash
# The mixed stage 2 of the guided candidate (session 15; plan.txt, written before these runs):
# the ADE loss on data/train_us101_b5, the plan-effect loss on data/train_us101_lib's groups.
# Needs what results/benchmarks/short_stage2/reproduce.sh needs, and data/train_us101_b5
# (results/benchmarks/branches5/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/mixed_stage2; M=data/models
$E train --data data/train_us101_b5 --config $D/train_mixed.yaml --init $M/guided_lat10_b5.pt --out $M/gm2.pt
CK=(); P=()  # the snapshots (s184 ... s920) and the run's own checkpoint (s1104)
for s in 184 368 552 736 920 1104; do
  n=s$s; f=$M/gm2.step$(printf '%06d' $s).pt; [ $s = 1104 ] && f=$M/gm2.pt
  CK+=(--checkpoint $n=$f); P+=(--predictor $n=$f)
done
for X in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${X#*:} "${CK[@]}" --checkpoint epg_mgcn=default --json $D/eval_${X%%:*}.json
done
# every snapshot judged at the default's own states of seeds 101-105, and stage 1 (0 steps) beside them
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out $D/same_states "${P[@]}" \
  --predictor stage1=$M/guided_lat10_b5.pt
rm $D/same_states/seed-*/decisions.csv
.venv/bin/python results/benchmarks/short_stage2/judge.py $D gm2 1104 > $D/outcome.txt
