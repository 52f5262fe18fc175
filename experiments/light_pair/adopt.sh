#!/usr/bin/env bash
# After the light_pair candidate s552 (data/models/glp.pt) was adopted by its rule (outcome.txt;
# run reproduce.sh and the paired run first: the judge compares with results/seeds_default, which
# this script then replaces): the shipped default's closed-loop results, its accuracy rows, the
# fine-tuned NGSIM row, the predictor's speed, and the held-out seeds 111-120.
set -euo pipefail
E=.venv/bin/epgsim; B=results/benchmarks; D=$B/light_pair; M=data/models
git show 3ae7592:epgsim/checkpoints/default.pt > $M/default_pair_lib.pt  # the pair-library default (commit 3ae7592)
cp $M/glp.pt epgsim/checkpoints/default.pt
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out results/seeds_default
mkdir -p results/run_default
$E run scenarios/us101_onramp.yaml --out results/run_default | tee results/run_default/terminal.txt
$E eval --data data/test_us101_v3 --checkpoint epg_mgcn=default --checkpoint no_plan=$M/no_plan_lib.pt \
  --checkpoint epg_mgcn_pair_lib=$M/default_pair_lib.pt --checkpoint epg_mgcn_v3data=$M/default_v3.pt \
  --checkpoint epg_mgcn_pair_b5=$M/epg_mgcn_pair.pt --json $B/eval_synthetic_default.json --plots $B/synthetic_default
$E train --data data/ngsim_dev/finetune --config configs/default_ngsim_finetune.yaml --init default --epochs 6 --out $M/glp_default_ft.pt
$E eval --data data/ngsim_dev/test --checkpoint epg_mgcn=default --checkpoint no_plan=$M/no_plan_lib.pt \
  --checkpoint epg_mgcn_pair_lib=$M/default_pair_lib.pt --checkpoint epg_mgcn_v3data=$M/default_v3.pt \
  --checkpoint epg_mgcn_pair_b5=$M/epg_mgcn_pair.pt --checkpoint epg_mgcn_finetuned=$M/glp_default_ft.pt \
  --json $B/eval_ngsim_default.json --plots $B/ngsim_default
$E tables $B
$E bench predict --json results/bench/predict.json
$E seeds scenarios/us101_onramp.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out data/light_pair_heldout
cp data/light_pair_heldout/selectors.json $D/selectors_heldout.json
