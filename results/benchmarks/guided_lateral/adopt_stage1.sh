#!/usr/bin/env bash
# After the stage-1 candidate was adopted by adoption_rule_stage1.txt (stage1/outcome.txt; run
# reproduce.sh's session-14 lines first: the judge compares with results/seeds_default, which this
# script replaces): the shipped default's closed-loop results, accuracy rows, the fine-tuned NGSIM
# row, the held-out selectors, the predictor and run benchmarks. Needs the checkpoints of
# pair_library/adopt.sh and same_data/reproduce.sh (default_v3.pt, epg_mgcn_pair.pt, no_plan_b5.pt).
set -euo pipefail
E=.venv/bin/epgsim; B=results/benchmarks; D=$B/guided_lateral; M=data/models
git show c0ff3f4:epgsim/checkpoints/default.pt > $M/default_pair_lib.pt  # the default of sessions 10-13
cp $D/guided_lat10_b5.pt epgsim/checkpoints/default.pt
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out results/seeds_default
$E run scenarios/us101_onramp.yaml --out results/run_default | tee results/run_default/terminal.txt
# no_plan: the same data and stage as the default (4 epochs on the five-branch set, same_data/)
$E eval --data data/test_us101_v3 --checkpoint epg_mgcn=default --checkpoint no_plan=$M/no_plan_b5.pt \
  --checkpoint epg_mgcn_pair_lib=$M/default_pair_lib.pt --checkpoint epg_mgcn_v3data=$M/default_v3.pt \
  --json $B/eval_synthetic_default.json --plots $B/synthetic_default
$E train --data data/ngsim_dev/finetune --config $D/train_ngsim_ft.yaml \
  --init default --epochs 6 --out $M/epg_mgcn_default_ft.pt
$E eval --data data/ngsim_dev/test --checkpoint epg_mgcn=default --checkpoint no_plan=$M/no_plan_b5.pt \
  --checkpoint epg_mgcn_pair_lib=$M/default_pair_lib.pt --checkpoint epg_mgcn_v3data=$M/default_v3.pt \
  --checkpoint epg_mgcn_finetuned=$M/epg_mgcn_default_ft.pt --json $B/eval_ngsim_default.json --plots $B/ngsim_default
.venv/bin/python -m epgsim.evaluate.accuracy table $B
cp $D/stage1/selectors_heldout.json $B/selectors_default_heldout.json  # the default's held-out 111-120
$E bench predict --json results/bench/predict.json
