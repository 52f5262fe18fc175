#!/usr/bin/env bash
# The baselines on the shipped default's own training data (2026-12-17). Since the pair-loss
# default EPG-MGCN is trained in two stages: 4 epochs on data/train_us101_b5 (five drawn
# branches per decision), then 1 epoch at lr 1e-4 on data/train_us101_lib (the closed loop's
# library plans as branches) with the plan-effect loss. No-plan and V-LSTM were still trained on
# the v3 data, so "EPG-MGCN against no-plan" mixed the use of the plan with the training set.
# Here no-plan is trained through the same two stages with the same settings (V-LSTM is not: its
# row stays the v3 data's; left for lack of time on 2026-12-17). The plan-effect
# loss is left out of the second stage: no-plan does not see the plan, so its predicted
# effect is exactly zero and that loss is a constant (no gradient); train_control.yaml is the same
# epoch without it. Needs data/train_us101_b5, data/train_us101_lib (branches5/ and
# pair_library/reproduce.sh), data/test_us101_v3 and data/ngsim_dev (experiments/accuracy/reproduce.sh), and the
# checkpoints that pair_library/adopt.sh made (tag pre-results-cleanup): data/models/default_v3.pt
# (git show 90fc8bc:epgsim/checkpoints/default.pt), epg_mgcn_pair.pt (pair_loss/reproduce.sh) and
# epg_mgcn_default_ft.pt (the pair-library default fine-tuned on data/ngsim_dev/finetune with
# configs/ablation_and_ngsim_finetune.yaml --epochs 6).
# Record: no-plan was started and stopped after 2 of the first stage's 4 epochs
# (its first epoch ran at low priority beside another job); a later run resumed it (`--resume`;
# tests/test_train_eval.py: a resumed run equals an uninterrupted one). The
# training times in the checkpoints were taken with other jobs on the cores.
set -euo pipefail
E=.venv/bin/epgsim; B=results/benchmarks; D=$B/same_data; M=data/models
for model in no_plan; do
  $E train --data data/train_us101_b5 --config configs/four_epochs.yaml --model $model --out $M/${model}_b5.pt
  $E train --data data/train_us101_lib --config experiments/pair_loss/train_control.yaml --model $model \
    --init $M/${model}_b5.pt --out $M/${model}_lib.pt
done
# the shipped models' accuracy files, with this no-plan as no_plan (in accuracy.md's
# "shipped" sections it replaces the v3-data one of eval_synthetic_v3.json / eval_ngsim_v3.json)
$E eval --data data/test_us101_v3 --checkpoint epg_mgcn=default --checkpoint no_plan=$M/no_plan_lib.pt \
  --checkpoint epg_mgcn_v3data=$M/default_v3.pt --checkpoint epg_mgcn_pair_b5=$M/epg_mgcn_pair.pt \
  --json $B/eval_synthetic_default.json --plots $B/synthetic_default
$E eval --data data/ngsim_dev/test --checkpoint epg_mgcn=default --checkpoint no_plan=$M/no_plan_lib.pt \
  --checkpoint epg_mgcn_v3data=$M/default_v3.pt --checkpoint epg_mgcn_pair_b5=$M/epg_mgcn_pair.pt \
  --checkpoint epg_mgcn_finetuned=$M/epg_mgcn_default_ft.pt --json $B/eval_ngsim_default.json --plots $B/ngsim_default
$E tables $B
