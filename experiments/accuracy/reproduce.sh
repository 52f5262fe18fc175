#!/usr/bin/env bash
# Reproduces every row of results/benchmarks/accuracy.md (run from the repository root with the
# virtual environment of `make install` active). About 3.5 hours on a 2-core CPU machine.
#
# 2026-12-14: the data generator now forks its branches instead of reloading saved states (README,
# "Training data"), so the two `epgsim generate` commands just below now make the v3 data, not
# the v2 data of accuracy.md's v2 sections (made with the generator of commit 7518f53 and
# earlier); the v2 blocks are kept as the record of how those rows were made. accuracy.md's v3
# sections (first) and the shipped default come from the two "v3" blocks at the end.
set -euo pipefail
B=results/benchmarks
M=data/models
mkdir -p "$M"

# data: the default training set, and a synthetic test set from seeds never used in training
epgsim generate scenarios/us101_onramp.yaml --out data/train_us101_v2 --episodes 200 --workers 2 --seed 1000
epgsim generate scenarios/us101_onramp.yaml --out data/test_us101 --episodes 12 --workers 2 --seed 5000
# real data: the 11 distinct scenes of ../shared/data/ngsim_us101_dev (23 files, 12 are byte copies),
# alternately into a fine-tuning half (6 files) and a test half (5 files)
python -m epgsim.predict.tables split-ngsim ../shared/data/ngsim_us101_dev data/ngsim_dev

# models. The default checkpoint (the EPG-MGCN row; epgsim/checkpoints/default.pt is a copy):
# alone on the machine, both cores, every window for 4 epochs (its training time is reported)
epgsim train --data data/train_us101_v2 --config configs/four_epochs.yaml --model epg_mgcn --out $M/epg_mgcn.pt
# the other main rows, two jobs at a time, one thread each, every window for 4 epochs
epgsim train --data data/train_us101_v2 --config configs/four_epochs_one_thread.yaml --model no_plan --out $M/no_plan.pt &
epgsim train --data data/train_us101_v2 --config configs/four_epochs_one_thread.yaml --model vlstm --out $M/vlstm.pt
wait
# the ablation rows on a 15,000-window subsample for 3 epochs (train.yaml: the first budget, 2026-12-13)
for m in A1 A2 A3 A4 A5 A6; do
  epgsim train --data data/train_us101_v2 --config configs/ablation_and_ngsim_finetune.yaml --model $m --max-windows 15000 --epochs 3 --out $M/$m.pt
done
epgsim train --data data/ngsim_dev/finetune --config configs/ablation_and_ngsim_finetune.yaml --model epg_mgcn --init $M/epg_mgcn.pt --epochs 6 --out $M/epg_mgcn_ft.pt

# evaluations (constant velocity is always included)
epgsim eval --data data/test_us101 --checkpoint vlstm=$M/vlstm.pt --checkpoint no_plan=$M/no_plan.pt \
  --checkpoint epg_mgcn=$M/epg_mgcn.pt --json $B/eval_synthetic.json --plots $B/synthetic
epgsim eval --data data/test_us101 $(for a in A1 A2 A3 A4 A5 A6; do echo --checkpoint $a=$M/$a.pt; done) \
  --json $B/eval_ablation.json
epgsim eval --data data/ngsim_dev/test --checkpoint vlstm=$M/vlstm.pt --checkpoint no_plan=$M/no_plan.pt \
  --checkpoint epg_mgcn=$M/epg_mgcn.pt --checkpoint epg_mgcn_finetuned=$M/epg_mgcn_ft.pt \
  --json $B/eval_ngsim.json --plots $B/ngsim
python -m epgsim.predict.tables plan-signal data/test_us101 $B/plan_signal.json
epgsim tables $B

# the plan-reading decoders (an epgsim extension) against EPG-MGCN at one small budget
# (40,000 windows, 2 epochs; 6,000 test windows): results/benchmarks/exp_plan_decoder.json
for m in epg_mgcn epg_mgcn_plan_decoder; do
  epgsim train --data data/train_us101_v2 --config configs/ablation_and_ngsim_finetune.yaml --model $m --max-windows 40000 --epochs 2 --out $M/exp_$m.pt
done
epgsim eval --data data/test_us101 --checkpoint base=$M/exp_epg_mgcn.pt --checkpoint pd=$M/exp_epg_mgcn_plan_decoder.pt \
  --max-windows 6000 --json $B/exp_plan_decoder.json

# an experiment, not adopted (docs/experiments.md, "Does fine-tuning on the closed loop's own plans with the ADE loss help?"): fine-tuning the
# default checkpoint on branches that play the closed loop's own plans
epgsim generate experiments/accuracy/us101_library_branches.yaml --out data/train_us101_library --episodes 20 --workers 2 --seed 7000
epgsim train --data data/train_us101_library --config configs/library_finetune.yaml --model epg_mgcn \
  --init epgsim/checkpoints/default.pt --out $M/epg_mgcn_lib.pt
epgsim eval --data data/test_us101 --checkpoint epg_mgcn=epgsim/checkpoints/default.pt \
  --checkpoint lib=$M/epg_mgcn_lib.pt --checkpoint no_plan=$M/no_plan.pt --json $B/exp_library_finetune_eval.json
epgsim run experiments/accuracy/us101_onramp_lib_ft.yaml --out /tmp/run_lib && cp /tmp/run_lib/summary.json $B/exp_library_finetune_run.json

# an experiment, not adopted (2026-12-14; docs/experiments.md, "Does weighting the neighbours behind the ego help?"): one more epoch from the
# default checkpoint with the loss of the neighbours behind the ego in planned windows weighted x4
epgsim train --data data/train_us101_v2 --config configs/behind_weighted_finetune.yaml --model epg_mgcn \
  --init epgsim/checkpoints/default.pt --out $M/epg_mgcn_behind_ft.pt
epgsim eval --data data/test_us101 --checkpoint epg_mgcn=epgsim/checkpoints/default.pt \
  --checkpoint behind_ft=$M/epg_mgcn_behind_ft.pt --checkpoint no_plan=$M/no_plan.pt --json $B/exp_behind_finetune_eval.json
epgsim eval --data data/ngsim_dev/test --checkpoint epg_mgcn=epgsim/checkpoints/default.pt \
  --checkpoint behind_ft=$M/epg_mgcn_behind_ft.pt --json $B/exp_behind_finetune_ngsim.json
epgsim run experiments/accuracy/us101_onramp_behind_ft.yaml --out /tmp/run_behind && cp /tmp/run_behind/summary.json $B/exp_behind_finetune_run.json

# v3 (2026-12-14): data from the forking generator, the default checkpoint retrained on them
# (adopted by the rule in experiments/accuracy/default_v3_adoption_rule.txt)
epgsim generate scenarios/us101_onramp.yaml --out data/test_us101_v3 --episodes 12 --workers 2 --seed 5000
epgsim generate scenarios/us101_onramp.yaml --out data/train_us101_v3 --episodes 200 --workers 2 --seed 1000
epgsim train --data data/train_us101_v3 --config configs/four_epochs.yaml --model epg_mgcn --out $M/epg_mgcn_v3.pt
git show 7518f53:epgsim/checkpoints/default.pt > $M/default_v2.pt  # the previous default (v2 data)
epgsim eval --data data/test_us101_v3 --checkpoint epg_mgcn_v3=$M/epg_mgcn_v3.pt --checkpoint epg_mgcn_v2=$M/default_v2.pt \
  --json $B/eval_synthetic_v3_2026-12-14_f9b577c.json --plots $B/synthetic_v3
epgsim eval --data data/ngsim_dev/test --checkpoint epg_mgcn_v3=$M/epg_mgcn_v3.pt --checkpoint epg_mgcn_v2=$M/default_v2.pt \
  --json $B/eval_ngsim_v3_2026-12-14_f9b577c.json

# v3, 2026-12-14: the other rows on the v3 data (alone on the machine, both cores, the default's
# settings), a fifth epoch of the default (rule: experiments/accuracy/default_v3e5_adoption_rule.txt), the ablation
# rows (15,000 windows x 3 epochs, as for v2) and the fine-tuned row; then the tables
epgsim train --data data/train_us101_v3 --config configs/four_epochs.yaml --model no_plan --out $M/no_plan_v3.pt
epgsim train --data data/train_us101_v3 --config configs/four_epochs.yaml --model vlstm --out $M/vlstm_v3.pt
cp $M/epg_mgcn_v3.pt $M/epg_mgcn_v3e5.pt; cp $M/epg_mgcn_v3.pt.state $M/epg_mgcn_v3e5.pt.state
epgsim train --data data/train_us101_v3 --config configs/four_epochs.yaml --model epg_mgcn --out $M/epg_mgcn_v3e5.pt --resume --epochs 5
python -m epgsim.predict.tables history $M/epg_mgcn_v3e5.pt  # the record in experiments/accuracy/default_v3e5_outcome.txt
for pair in "A1 A2" "A3 A4" "A5 A6"; do
  set -- $pair
  epgsim train --data data/train_us101_v3 --config configs/ablation_and_ngsim_finetune.yaml --model $1 --max-windows 15000 --epochs 3 --out $M/${1}_v3.pt &
  epgsim train --data data/train_us101_v3 --config configs/ablation_and_ngsim_finetune.yaml --model $2 --max-windows 15000 --epochs 3 --out $M/${2}_v3.pt
  wait
done
epgsim eval --data data/test_us101_v3 $(for a in A1 A2 A3 A4 A5 A6; do echo --checkpoint $a=$M/${a}_v3.pt; done) \
  --json $B/eval_ablation_v3.json
DEFAULT=$M/epg_mgcn_v3.pt  # the default: the fifth epoch was not adopted (validation ADE 0.816 against 0.815)
epgsim train --data data/ngsim_dev/finetune --config configs/ablation_and_ngsim_finetune.yaml --model epg_mgcn --init $DEFAULT --epochs 6 --out $M/epg_mgcn_v3_ft.pt
epgsim eval --data data/test_us101_v3 --checkpoint vlstm=$M/vlstm_v3.pt --checkpoint no_plan=$M/no_plan_v3.pt \
  --checkpoint epg_mgcn=$DEFAULT --checkpoint epg_mgcn_v2data=$M/default_v2.pt \
  --json $B/eval_synthetic_v3.json --plots $B/synthetic_v3
epgsim eval --data data/ngsim_dev/test --checkpoint vlstm=$M/vlstm_v3.pt --checkpoint no_plan=$M/no_plan_v3.pt \
  --checkpoint epg_mgcn=$DEFAULT --checkpoint epg_mgcn_v2data=$M/default_v2.pt --checkpoint epg_mgcn_finetuned=$M/epg_mgcn_v3_ft.pt \
  --json $B/eval_ngsim_v3.json --plots $B/ngsim_v3
python -m epgsim.predict.tables plan-signal data/test_us101_v3 $B/plan_signal_v3.json
epgsim tables $B

# 2026-12-17: the shipped default and accuracy.md's first sections ("the shipped models") come
# from these, in this order (each judge compares with results/seeds_default as it stood then;
# the adopt.sh of pair_loss and pair_library, which replaced results/seeds_default and run_default
# at their adoptions, are kept by the tag pre-results-cleanup):
#   bash experiments/branches5/reproduce.sh          # the five-branch data (data/train_us101_b5) and model
#   bash experiments/pair_loss/reproduce.sh          # the pair-loss model, adopted then
#   bash experiments/pair_library/reproduce.sh       # the library-branch data (data/train_us101_lib), adopted then
#   bash experiments/same_data/reproduce.sh          # no-plan through the same two stages
#   bash experiments/guided_lateral/reproduce.sh     # stage 1 of the shipped default (configs/default_stage1.yaml)
#   bash experiments/short_stage2/reproduce.sh
#   bash experiments/light_pair/reproduce.sh && bash experiments/light_pair/adopt.sh  # stage 2 (configs/default.yaml), adopted
#   bash experiments/ngsim_finetune_baselines/reproduce.sh && bash experiments/ablation_ngsim/reproduce.sh
