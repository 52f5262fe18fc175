#!/usr/bin/env bash
# The plan-effect loss at a quarter of its weight in the guided candidate's short stage 2 (2026-12-17;
# plan.txt, written before these runs): the shipped default's stage 2 (configs/default.yaml).
# Needs what experiments/short_stage2/reproduce.sh needs.
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/light_pair; M=data/models
$E train --data data/train_us101_lib --config configs/default.yaml --init $M/guided_lat10_b5.pt --out $M/glp.pt
# the snapshots and the run's own checkpoint, measured and judged (plan.txt)
experiments/short_stage2/evaluate_snapshots.sh $D glp "92 184 276 368 460 552"
# (f) for the selected candidate (s552, the run's own checkpoint) at the same states of fresh seeds, then the judge again
.venv/bin/python experiments/selector_power/paired.py $M/glp.pt 161,162,163,164,165,166,167,168,169,170 > $D/paired_161-170.txt
.venv/bin/python experiments/short_stage2/judge.py $D glp 552 > $D/outcome.txt
