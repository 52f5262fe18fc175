#!/usr/bin/env bash
# The 2026-12-17 probes (tuning only), judged on the closed-loop decisions of seeds 121-123, which
# no adoption rule uses. Needs data/train_us101_lib (experiments/pair_library/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/plan_decoder_ft; M=data/models; P=.venv/bin/python; EX=experiments/plan_decoder_ft
$P experiments/plan_effect_breakdown/dump.py 121,122,123 data/analysis_tune
# fine-tunes of the shipped default (--init default)
$E train --data data/train_us101_lib --config $EX/probe_lr1e-4.yaml --init default --out $M/probe_guided_lr1e-4.pt
$E train --data data/train_us101_lib --config $EX/probe_lr1e-3.yaml --init default --out $M/probe_guided_lr1e-3.pt
$E train --data data/train_us101_lib --config $EX/probe_lat10.yaml --init default --out $M/probe_lat10.pt
$E train --data data/train_us101_lib --config $EX/probe_control.yaml --init default --out $M/probe_control.pt
# from scratch
for c in scratch_lat1 scratch_lat10 scratch_guided_lat10; do
  $E train --data data/train_us101_lib --config $D/probe_$c.yaml --out $M/probe_$c.pt
done
$P experiments/plan_effect_breakdown/breakdown.py data/analysis_tune \
  ft_guided_lr1e-4=$M/probe_guided_lr1e-4.pt ft_guided_lr1e-3=$M/probe_guided_lr1e-3.pt ft_lat10=$M/probe_lat10.pt \
  ft_control=$M/probe_control.pt scratch_lat1=$M/probe_scratch_lat1.pt scratch_lat10=$M/probe_scratch_lat10.pt \
  scratch_guided_lat10=$M/probe_scratch_guided_lat10.pt > $D/probes_breakdown.txt
