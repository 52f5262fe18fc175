#!/usr/bin/env bash
# 2026-12-17: the ablation rows A1-A6 on the real US-101 test half, zero-shot and fine-tuned, as
# the accuracy target asks of both tables. The v3 rows' checkpoints of 2026-12-14 were not kept: they are
# retrained first with the 2026-12-14 command (experiments/accuracy/reproduce.sh: 15,000 windows of
# data/train_us101_v3 x 3 epochs, configs/ablation_and_ngsim_finetune.yaml, two rows at a time), which also
# checks that the v3 ablation table reproduces (eval_ablation_v3_retrained.json against
# ../eval_ablation_v3.json). Each row is then fine-tuned on the other half as the default was
# (configs/ablation_and_ngsim_finetune.yaml, --epochs 6, --init the row).
set -euo pipefail
E=.venv/bin/epgsim; B=results/benchmarks; D=$B/ablation_ngsim; M=data/models
for pair in "A1 A2" "A3 A4" "A5 A6"; do
  set -- $pair
  $E train --data data/train_us101_v3 --config configs/ablation_and_ngsim_finetune.yaml --model $1 --max-windows 15000 --epochs 3 --out $M/${1}_v3.pt &
  $E train --data data/train_us101_v3 --config configs/ablation_and_ngsim_finetune.yaml --model $2 --max-windows 15000 --epochs 3 --out $M/${2}_v3.pt
  wait
done
for pair in "A1 A2" "A3 A4" "A5 A6"; do
  set -- $pair
  $E train --data data/ngsim_dev/finetune --config configs/ablation_and_ngsim_finetune.yaml --model $1 --init $M/${1}_v3.pt --epochs 6 --out $M/${1}_v3_ft.pt &
  $E train --data data/ngsim_dev/finetune --config configs/ablation_and_ngsim_finetune.yaml --model $2 --init $M/${2}_v3.pt --epochs 6 --out $M/${2}_v3_ft.pt
  wait
done
$E eval --data data/test_us101_v3 $(for a in A1 A2 A3 A4 A5 A6; do echo --checkpoint $a=$M/${a}_v3.pt; done) \
  --json $D/eval_ablation_v3_retrained.json
$E eval --data data/ngsim_dev/test $(for a in A1 A2 A3 A4 A5 A6; do echo --checkpoint $a=$M/${a}_v3.pt --checkpoint ${a}_finetuned=$M/${a}_v3_ft.pt; done) \
  --json $D/eval_ablation_ngsim.json
