#!/usr/bin/env bash
# The baselines on the shipped default's own training data (session 11). Since session 10 the
# default EPG-MGCN is trained in two stages: 4 epochs on data/train_us101_b5 (five drawn
# branches per decision), then 1 epoch at lr 1e-4 on data/train_us101_lib (the closed loop's
# library plans as branches) with the plan-effect loss. No-plan and V-LSTM were still trained on
# the v3 data, so "EPG-MGCN against no-plan" mixed the use of the plan with the training set.
# Here no-plan is trained through the same two stages with the same settings (V-LSTM is not, yet:
# no time for it in session 11; its row stays the v3 data's). The plan-effect
# loss is left out of the second stage: no-plan does not see the plan, so its predicted effect
# is exactly zero and that loss is a constant (no gradient); train_control.yaml is the same
# epoch without it. Needs data/train_us101_b5, data/train_us101_lib (branches5/ and
# pair_library/reproduce.sh), data/test_us101_v3 and data/ngsim_dev (../reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; B=results/benchmarks; D=$B/same_data; M=data/models
for model in no_plan; do
  $E train --data data/train_us101_b5 --config $B/train_default.yaml --model $model --out $M/${model}_b5.pt
  $E train --data data/train_us101_lib --config $B/pair_loss/train_control.yaml --model $model \
    --init $M/${model}_b5.pt --out $M/${model}_lib.pt
done
$E eval --data data/test_us101_v3 --checkpoint no_plan=$M/no_plan_lib.pt \
  --checkpoint epg_mgcn=default --json $D/eval_synthetic.json --plots $D/synthetic
$E eval --data data/ngsim_dev/test --checkpoint no_plan=$M/no_plan_lib.pt \
  --checkpoint epg_mgcn=default --json $D/eval_ngsim.json --plots $D/ngsim
