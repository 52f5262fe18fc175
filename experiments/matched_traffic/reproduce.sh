#!/usr/bin/env bash
# Matched-traffic experiment (2026-12-17; the rule fixed before the data existed:
# adoption_rule.txt). Needs data/models/epg_mgcn_b5.pt (results/benchmarks/branches5/
# reproduce.sh), data/test_us101_v3 and data/ngsim_dev (experiments/accuracy/reproduce.sh). The
# judge (last line) compares with results/seeds_default as it stood before this experiment (the
# pair_library default's: `git show 169bd67:results/seeds_default/...`).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/matched_traffic; M=data/models; EX=experiments/matched_traffic
$E generate $EX/us101_onramp_library_matched.yaml --out data/train_us101_lib_matched --episodes 200 --workers 2 --seed 1000
$E train --data data/train_us101_lib_matched --config experiments/pair_loss/train_pair.yaml --model epg_mgcn \
  --init $M/epg_mgcn_b5.pt --out $M/epg_mgcn_matched.pt
for S in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${S#*:} --checkpoint epg_mgcn_matched=$M/epg_mgcn_matched.pt --checkpoint epg_mgcn=default \
    --json $D/eval_${S%%:*}.json
done
$E seeds $EX/us101_onramp_matched_model.yaml --seeds 101,102,103,104,105 --out $D/seeds && rm $D/seeds/seed-*/decisions.csv
.venv/bin/python experiments/judge/judge_checkpoint.py $D epg_mgcn_matched $M/epg_mgcn_matched.pt > $D/outcome.txt
