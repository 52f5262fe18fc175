#!/usr/bin/env bash
# The plan-effect loss at a quarter of its weight in the guided candidate's short stage 2 (session
# 15; plan.txt, written before these runs). Needs what results/benchmarks/short_stage2/
# reproduce.sh needs.
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/light_pair; M=data/models
$E train --data data/train_us101_lib --config $D/train_light.yaml --init $M/guided_lat10_b5.pt --out $M/glp.pt
# the snapshots and the run's own checkpoint, measured and judged (plan.txt)
results/benchmarks/short_stage2/evaluate_snapshots.sh $D glp "92 184 276 368 460 552"
# (f) for the selected candidate (s552, the run's own checkpoint) at the same states of fresh seeds, then the judge again
.venv/bin/python results/benchmarks/selector_power/paired.py $M/glp.pt 161,162,163,164,165,166,167,168,169,170 > $D/paired_161-170.txt
.venv/bin/python results/benchmarks/short_stage2/judge.py $D glp 552 > $D/outcome.txt
