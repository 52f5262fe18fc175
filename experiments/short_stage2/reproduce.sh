#!/usr/bin/env bash
# The short stage 2 of the guided candidate (session 15; plan.txt, written before these runs).
# Needs data/models/guided_lat10_b5.pt (results/benchmarks/guided_lateral/reproduce.sh; a copy
# is committed there), data/train_us101_lib (results/benchmarks/pair_library/reproduce.sh),
# data/test_us101_v3 and data/ngsim_dev (results/benchmarks/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/short_stage2; M=data/models
$E train --data data/train_us101_lib --config $D/train_stage2_short.yaml --init $M/guided_lat10_b5.pt --out $M/gs2.pt
# the snapshots and the run's own checkpoint, measured and judged (plan.txt)
results/benchmarks/short_stage2/evaluate_snapshots.sh $D gs2 "92 184 276 368 460 552"
