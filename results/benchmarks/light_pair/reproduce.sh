#!/usr/bin/env bash
# The plan-effect loss at a quarter of its weight in the guided candidate's short stage 2 (session
# 15; plan.txt, written before these runs). Needs what results/benchmarks/short_stage2/
# reproduce.sh needs.
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/light_pair; M=data/models
$E train --data data/train_us101_lib --config $D/train_light.yaml --init $M/guided_lat10_b5.pt --out $M/glp.pt
CK=(); P=()  # the snapshots (s092 ... s460) and the run's own checkpoint (s552)
for s in 92 184 276 368 460 552; do
  n=$(printf 's%03d' $s); f=$M/glp.step$(printf '%06d' $s).pt; [ $s = 552 ] && f=$M/glp.pt
  CK+=(--checkpoint $n=$f); P+=(--predictor $n=$f)
done
for X in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${X#*:} "${CK[@]}" --checkpoint epg_mgcn=default --json $D/eval_${X%%:*}.json
done
# every snapshot judged at the default's own states of seeds 101-105
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out $D/same_states "${P[@]}"
rm $D/same_states/seed-*/decisions.csv
.venv/bin/python results/benchmarks/short_stage2/judge.py $D glp 552 > $D/outcome.txt
