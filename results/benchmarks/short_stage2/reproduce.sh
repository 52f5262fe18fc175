#!/usr/bin/env bash
# The short stage 2 of the guided candidate (session 15; plan.txt, written before these runs).
# Needs data/models/guided_lat10_b5.pt (results/benchmarks/guided_lateral/reproduce.sh; a copy
# is committed there), data/train_us101_lib (results/benchmarks/pair_library/reproduce.sh),
# data/test_us101_v3 and data/ngsim_dev (results/benchmarks/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/short_stage2; M=data/models
$E train --data data/train_us101_lib --config $D/train_stage2_short.yaml --init $M/guided_lat10_b5.pt --out $M/gs2.pt
CK=(); P=()  # the snapshots (s092 ... s460) and the run's own checkpoint (s552)
for s in 92 184 276 368 460 552; do
  n=$(printf 's%03d' $s); f=$M/gs2.step$(printf '%06d' $s).pt; [ $s = 552 ] && f=$M/gs2.pt
  CK+=(--checkpoint $n=$f); P+=(--predictor $n=$f)
done
for X in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${X#*:} "${CK[@]}" --checkpoint epg_mgcn=default --json $D/eval_${X%%:*}.json
done
# every snapshot judged at the default's own states of seeds 101-105
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out $D/same_states "${P[@]}"
rm $D/same_states/seed-*/decisions.csv
.venv/bin/python $D/judge.py > $D/outcome.txt
