#!/usr/bin/env bash
# The short stage 2 of the guided candidate (2026-12-17; plan.txt, written before these runs).
# Needs data/models/guided_lat10_b5.pt (experiments/guided_lateral/reproduce.sh; a copy
# is committed as results/benchmarks/guided_lateral/guided_lat10_b5.pt), data/train_us101_lib (experiments/pair_library/reproduce.sh),
# data/test_us101_v3 and data/ngsim_dev (experiments/accuracy/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/short_stage2; M=data/models; EX=experiments/short_stage2
$E train --data data/train_us101_lib --config $EX/train_stage2_short.yaml --init $M/guided_lat10_b5.pt --out $M/gs2.pt
# the snapshots and the run's own checkpoint, measured and judged (plan.txt)
experiments/short_stage2/evaluate_snapshots.sh $D gs2 "92 184 276 368 460 552"
