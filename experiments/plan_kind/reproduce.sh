#!/usr/bin/env bash
# The plan-kind experiment (2026-12-17; the rule fixed before the model existed: adoption_rule.txt).
# Needs data/train_us101_v3, data/test_us101_v3 and data/ngsim_dev (experiments/accuracy/reproduce.sh
# makes them: the two `epgsim generate` commands of its v3 block and `tables split-ngsim`).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/plan_kind; M=data/models; EX=experiments/plan_kind
$E train --data data/train_us101_v3 --config $EX/train.yaml --out $M/epg_mgcn_plan_kind.pt
# (a), (b): the v3 test set, beside the default and CV; (c): the real US-101 test half, zero-shot
$E eval --data data/test_us101_v3 --checkpoint epg_mgcn_plan_kind=$M/epg_mgcn_plan_kind.pt \
  --checkpoint epg_mgcn=epgsim/checkpoints/default.pt --json $D/eval_synthetic.json
$E eval --data data/ngsim_dev/test --checkpoint epg_mgcn_plan_kind=$M/epg_mgcn_plan_kind.pt \
  --checkpoint epg_mgcn=epgsim/checkpoints/default.pt --json $D/eval_ngsim.json
# the diagnosis: the same windows read with their own kind, all as counterfactual, all as recorded
.venv/bin/python $EX/read_as.py $M/epg_mgcn_plan_kind.pt data/test_us101_v3 $D/read_as.json
# (d): the closed loop on seeds 101-105 with the new checkpoint (the default's: results/seeds_default)
$E seeds $EX/us101_onramp_plan_kind.yaml --seeds 101,102,103,104,105 --out $D/seeds && rm $D/seeds/seed-*/decisions.csv
.venv/bin/python experiments/judge/judge_checkpoint.py $D epg_mgcn_plan_kind $M/epg_mgcn_plan_kind.pt > $D/outcome.txt
