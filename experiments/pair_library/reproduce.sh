#!/usr/bin/env bash
# Library-branch pair-loss experiment (2026-12-17; the rule fixed before the data existed:
# adoption_rule.txt). Needs data/models/epg_mgcn_b5.pt (results/benchmarks/branches5/
# reproduce.sh), data/test_us101_v3 and data/ngsim_dev (experiments/accuracy/reproduce.sh), and the
# pair-loss default adopted (results/benchmarks/pair_loss/: its seeds_default is the baseline).
# The judge (last line) compares with results/seeds_default as it stood before this adoption
# (pair_loss: `git show 90fc8bc:results/seeds_default/...`; pair_library: the pair_loss default's).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/pair_library; M=data/models; EX=experiments/pair_library
$E generate configs/data/us101_onramp_library.yaml --out data/train_us101_lib --episodes 200 --workers 2 --seed 1000
$E train --data data/train_us101_lib --config experiments/pair_loss/train_pair.yaml --model epg_mgcn \
  --init $M/epg_mgcn_b5.pt --out $M/epg_mgcn_pair_lib.pt
for S in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${S#*:} --checkpoint epg_mgcn_pair_lib=$M/epg_mgcn_pair_lib.pt --checkpoint epg_mgcn=default \
    --json $D/eval_${S%%:*}.json
done
$E seeds $EX/us101_onramp_pair_lib_model.yaml --seeds 101,102,103,104,105 --out $D/seeds && rm $D/seeds/seed-*/decisions.csv
.venv/bin/python experiments/judge/judge_checkpoint.py $D epg_mgcn_pair_lib $M/epg_mgcn_pair_lib.pt > $D/outcome.txt
