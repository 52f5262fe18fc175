#!/usr/bin/env bash
# After the matched-traffic model was adopted by its rule (outcome.txt; run reproduce.sh first:
# its judge compares with results/seeds_default, which this script then replaces): the shipped
# default's closed-loop results, its accuracy rows, the fine-tuned NGSIM row.
set -euo pipefail
E=.venv/bin/epgsim; B=results/benchmarks; M=data/models
git show 169bd67:epgsim/checkpoints/default.pt > $M/default_pair_lib.pt  # the default of session 10
cp $M/epg_mgcn_matched.pt epgsim/checkpoints/default.pt
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out results/seeds_default
$E run scenarios/us101_onramp.yaml --out results/run_default
$E eval --data data/test_us101_v3 --checkpoint epg_mgcn=default --checkpoint epg_mgcn_v3data=$M/default_v3.pt \
  --checkpoint epg_mgcn_pair_b5=$M/epg_mgcn_pair.pt --checkpoint epg_mgcn_pair_lib=$M/default_pair_lib.pt \
  --json $B/eval_synthetic_default.json --plots $B/synthetic_default
$E train --data data/ngsim_dev/finetune --config $B/train.yaml --model epg_mgcn --init default --epochs 6 --out $M/epg_mgcn_default_ft.pt
$E eval --data data/ngsim_dev/test --checkpoint epg_mgcn=default --checkpoint epg_mgcn_v3data=$M/default_v3.pt \
  --checkpoint epg_mgcn_pair_b5=$M/epg_mgcn_pair.pt --checkpoint epg_mgcn_pair_lib=$M/default_pair_lib.pt \
  --checkpoint epg_mgcn_finetuned=$M/epg_mgcn_default_ft.pt --json $B/eval_ngsim_default.json --plots $B/ngsim_default
.venv/bin/python -m epgsim.evaluate.accuracy table $B
