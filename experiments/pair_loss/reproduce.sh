#!/usr/bin/env bash
# Pair-loss experiment (2026-12-17; the rule fixed before the loss existed: adoption_rule.txt).
# Needs data/train_us101_b5 and data/models/epg_mgcn_b5.pt (results/benchmarks/branches5/
# reproduce.sh makes them), data/test_us101_v3 and data/ngsim_dev (experiments/accuracy/reproduce.sh).
# The judge (last line) compares with results/seeds_default as it stood before this adoption
# (pair_loss: `git show 90fc8bc:results/seeds_default/...`; pair_library: the pair_loss default's).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/pair_loss; M=data/models; EX=experiments/pair_loss
$E train --data data/train_us101_b5 --config $EX/train_pair.yaml --model epg_mgcn --init $M/epg_mgcn_b5.pt --out $M/epg_mgcn_pair.pt
$E train --data data/train_us101_b5 --config $EX/train_control.yaml --model epg_mgcn --init $M/epg_mgcn_b5.pt --out $M/epg_mgcn_b5e5.pt
for S in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${S#*:} --checkpoint epg_mgcn_pair=$M/epg_mgcn_pair.pt --checkpoint epg_mgcn_b5e5=$M/epg_mgcn_b5e5.pt \
    --checkpoint epg_mgcn=epgsim/checkpoints/default.pt --json $D/eval_${S%%:*}.json
done
$E seeds $EX/us101_onramp_pair_model.yaml --seeds 101,102,103,104,105 --out $D/seeds && rm $D/seeds/seed-*/decisions.csv
$E seeds $EX/us101_onramp_control_model.yaml --seeds 101,102,103,104,105 --out $D/seeds_control && rm $D/seeds_control/seed-*/decisions.csv
.venv/bin/python experiments/judge/judge_checkpoint.py $D epg_mgcn_pair $M/epg_mgcn_pair.pt > $D/outcome.txt
