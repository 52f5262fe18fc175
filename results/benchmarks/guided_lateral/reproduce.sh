#!/usr/bin/env bash
# The guided-decoder, lateral-scale-10 experiment (session 13; rule: adoption_rule.txt, written
# before the candidate was trained). Needs data/train_us101_b5 (results/benchmarks/branches5/
# reproduce.sh), data/train_us101_lib (results/benchmarks/pair_library/reproduce.sh),
# data/test_us101_v3 and data/ngsim_dev (results/benchmarks/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/guided_lateral; M=data/models
$E train --data data/train_us101_b5 --config $D/train_stage1.yaml --out $M/guided_lat10_b5.pt
$E train --data data/train_us101_lib --config $D/train_stage2.yaml --init $M/guided_lat10_b5.pt --out $M/guided_lat10.pt
for S in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${S#*:} --checkpoint guided_lat10=$M/guided_lat10.pt --checkpoint epg_mgcn=default \
    --json $D/eval_${S%%:*}.json
done
$E seeds $D/us101_onramp_guided_lat10.yaml --seeds 101,102,103,104,105 --out $D/seeds && rm $D/seeds/seed-*/decisions.csv
$E seeds $D/us101_onramp_guided_lat10.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out data/guided_lat10_heldout
cp data/guided_lat10_heldout/selectors.json $D/selectors_heldout.json
.venv/bin/python results/benchmarks/judge_checkpoint.py $D guided_lat10 $M/guided_lat10.pt > $D/outcome.txt
# the stages on the tuning seeds' decisions (results/benchmarks/plan_decoder_ft/reproduce.sh makes data/analysis_tune)
.venv/bin/python results/benchmarks/plan_effect_breakdown/breakdown.py data/analysis_tune b5=$M/epg_mgcn_b5.pt \
  gl_b5=$M/guided_lat10_b5.pt > $D/stage1_tuning_breakdown.txt
.venv/bin/python results/benchmarks/plan_effect_breakdown/breakdown.py data/analysis_tune gl=$M/guided_lat10.pt \
  > $D/stage2_tuning_breakdown.txt
# session 14: the candidate after stage 1 only, under adoption_rule_stage1.txt
S=$D/stage1; mkdir -p $S; cp $D/adoption_rule_stage1.txt $S/adoption_rule.txt
for X in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
  $E eval --data ${X#*:} --checkpoint guided_lat10_b5=$M/guided_lat10_b5.pt --checkpoint epg_mgcn=default \
    --json $S/eval_${X%%:*}.json
done
$E seeds $D/us101_onramp_guided_lat10_b5.yaml --seeds 101,102,103,104,105 --out $S/seeds && rm $S/seeds/seed-*/decisions.csv
$E seeds $D/us101_onramp_guided_lat10_b5.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out data/guided_lat10_b5_heldout
cp data/guided_lat10_b5_heldout/selectors.json $S/selectors_heldout.json
.venv/bin/python results/benchmarks/judge_checkpoint.py $S guided_lat10_b5 $M/guided_lat10_b5.pt > $S/outcome.txt
# what one training step costs, the default against the candidate, in one run
.venv/bin/python $D/step_cost.py data/train_us101_b5 > $D/step_cost.txt
# the held-out runs' safety events and plan-effect shares: the default's (entrant_check/reproduce.sh's
# data/entrant_off_heldout) and the two guided checkpoints'
for d in data/entrant_off_heldout data/guided_lat10_heldout data/guided_lat10_b5_heldout; do
  .venv/bin/python results/benchmarks/closed_loop_events.py $d; echo
done > $D/heldout_events.txt
