#!/usr/bin/env bash
# 2026-12-17: the NGSIM fine-tuned rows of the baselines (V-LSTM, no-plan) beside the shipped
# default's, fine-tuned as it was (configs/ablation_and_ngsim_finetune.yaml with --epochs 6, as light_pair/adopt.sh: lr 1e-3,
# x0.1 after epoch 3, early stopping on 10% of the fine-tune half's windows; --init from the
# zero-shot checkpoint), on the same half (data/ngsim_dev/finetune), judged on the other half
# (data/ngsim_dev/test; the split: experiments/accuracy/reproduce.sh, `tables split-ngsim`).
# V-LSTM's v3 checkpoint of 2026-12-14 was not kept: it is retrained first with the 2026-12-14 command.
set -euo pipefail
E=.venv/bin/epgsim; B=results/benchmarks; D=$B/ngsim_finetune_baselines; M=data/models
[ -f $M/vlstm_v3.pt ] || $E train --data data/train_us101_v3 --config configs/four_epochs.yaml --model vlstm --out $M/vlstm_v3.pt
$E train --data data/ngsim_dev/finetune --config configs/ablation_and_ngsim_finetune.yaml --model vlstm --init $M/vlstm_v3.pt --epochs 6 --out $M/vlstm_v3_ft.pt
$E train --data data/ngsim_dev/finetune --config configs/ablation_and_ngsim_finetune.yaml --model no_plan --init $M/no_plan_lib.pt --epochs 6 --out $M/no_plan_lib_ft.pt
$E eval --data data/ngsim_dev/test --checkpoint vlstm=$M/vlstm_v3.pt --checkpoint vlstm_finetuned=$M/vlstm_v3_ft.pt \
  --checkpoint no_plan=$M/no_plan_lib.pt --checkpoint no_plan_finetuned=$M/no_plan_lib_ft.pt \
  --checkpoint epg_mgcn=default --checkpoint epg_mgcn_finetuned=$M/glp_default_ft.pt --json $D/eval_ngsim.json
$E eval --data data/test_us101_v3 --checkpoint vlstm=$M/vlstm_v3.pt --json $D/eval_synthetic_vlstm_retrained.json
