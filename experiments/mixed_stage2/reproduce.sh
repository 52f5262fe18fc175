#!/usr/bin/env bash
# The mixed stage 2 of the guided candidate (2026-12-17; plan.txt, written before these runs):
# the ADE loss on data/train_us101_b5, the plan-effect loss on data/train_us101_lib's groups.
# Needs what experiments/short_stage2/reproduce.sh needs, and data/train_us101_b5
# (experiments/branches5/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/mixed_stage2; M=data/models; EX=experiments/mixed_stage2
$E train --data data/train_us101_b5 --config $EX/train_mixed.yaml --init $M/guided_lat10_b5.pt --out $M/gm2.pt
# the snapshots and the run's own checkpoint, measured and judged (plan.txt); stage 1 (0 steps) beside them
EXTRA_PREDICTORS="--predictor stage1=$M/guided_lat10_b5.pt" experiments/short_stage2/evaluate_snapshots.sh $D gm2 "184 368 552 736 920 1104"
