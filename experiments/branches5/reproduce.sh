#!/usr/bin/env bash
# Five counterfactual branches per decision in the training data (2026-12-17; the rule fixed
# before the data existed: adoption_rule.txt). Needs data/test_us101_v3 and data/ngsim_dev
# (experiments/accuracy/reproduce.sh makes them).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/branches5; M=data/models; EX=experiments/branches5
$E generate configs/data/us101_onramp_branches5.yaml --out data/train_us101_b5 --episodes 200 --workers 2 --seed 1000
$E train --data data/train_us101_b5 --config configs/four_epochs.yaml --model epg_mgcn --out $M/epg_mgcn_b5.pt
$E eval --data data/test_us101_v3 --checkpoint epg_mgcn_b5=$M/epg_mgcn_b5.pt \
  --checkpoint epg_mgcn=epgsim/checkpoints/default.pt --json $D/eval_synthetic.json
$E eval --data data/ngsim_dev/test --checkpoint epg_mgcn_b5=$M/epg_mgcn_b5.pt \
  --checkpoint epg_mgcn=epgsim/checkpoints/default.pt --json $D/eval_ngsim.json
$E seeds $EX/us101_onramp_b5_model.yaml --seeds 101,102,103,104,105 --out $D/seeds && rm $D/seeds/seed-*/decisions.csv
.venv/bin/python experiments/judge/judge_checkpoint.py $D epg_mgcn_b5 $M/epg_mgcn_b5.pt > $D/outcome.txt
