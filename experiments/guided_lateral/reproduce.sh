#!/usr/bin/env bash
# The guided-decoder, lateral-scale-10 experiment (2026-12-17; rule: adoption_rule.txt, written
# before the candidate was trained; then its stage-1 checkpoint under
# adoption_rule_stage1.txt). Needs data/train_us101_b5 (experiments/branches5/
# reproduce.sh), data/train_us101_lib (experiments/pair_library/reproduce.sh),
# data/test_us101_v3 and data/ngsim_dev (experiments/accuracy/reproduce.sh).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/guided_lateral; M=data/models; EX=experiments/guided_lateral

# judge NAME OUTDIR: the rule's evaluations of $M/NAME.pt (scenario $EX/us101_onramp_NAME.yaml) and
# the judge, into OUTDIR; the held-out closed loop keeps its decisions in data/NAME_heldout
judge() {
  local name=$1 out=$2
  mkdir -p $out
  for X in synthetic:data/test_us101_v3 ngsim:data/ngsim_dev/test; do
    $E eval --data ${X#*:} --checkpoint $name=$M/$name.pt --checkpoint epg_mgcn=default --json $out/eval_${X%%:*}.json
  done
  $E seeds $EX/us101_onramp_$name.yaml --seeds 101,102,103,104,105 --out $out/seeds && rm $out/seeds/seed-*/decisions.csv
  $E seeds $EX/us101_onramp_$name.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out data/${name}_heldout
  cp data/${name}_heldout/selectors.json $out/selectors_heldout.json
  .venv/bin/python experiments/judge/judge_checkpoint.py $out $name $M/$name.pt > $out/outcome.txt
}

$E train --data data/train_us101_b5 --config configs/default_stage1.yaml --out $M/guided_lat10_b5.pt
$E train --data data/train_us101_lib --config $EX/train_stage2.yaml --init $M/guided_lat10_b5.pt --out $M/guided_lat10.pt
judge guided_lat10 $D
# the stages on the tuning seeds' decisions (experiments/plan_decoder_ft/reproduce.sh makes data/analysis_tune)
.venv/bin/python experiments/plan_effect_breakdown/breakdown.py data/analysis_tune b5=$M/epg_mgcn_b5.pt \
  gl_b5=$M/guided_lat10_b5.pt > $D/stage1_tuning_breakdown.txt
.venv/bin/python experiments/plan_effect_breakdown/breakdown.py data/analysis_tune gl=$M/guided_lat10.pt \
  > $D/stage2_tuning_breakdown.txt
# then the candidate after stage 1 only, under adoption_rule_stage1.txt (the judge names its copy
# $EX/stage1/adoption_rule.txt)
mkdir -p $D/stage1
judge guided_lat10_b5 $D/stage1
# what one training step costs, the default against the candidate, in one run
.venv/bin/python $EX/step_cost.py data/train_us101_b5 > $D/step_cost.txt
# the held-out runs' safety events and plan-effect shares: the default's (entrant_check/reproduce.sh's
# data/entrant_off_heldout) and the two guided checkpoints'
for d in data/entrant_off_heldout data/guided_lat10_heldout data/guided_lat10_b5_heldout; do
  .venv/bin/python experiments/closed_loop/closed_loop_events.py $d; echo
done > $D/heldout_events.txt
