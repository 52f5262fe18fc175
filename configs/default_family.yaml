# The shipped `family` checkpoint (epgsim/checkpoints/family.pt): the default fine-tuned on the family of roads (scenarios/families/default.yaml):
# from the previous default (configs/default_stage1.yaml then configs/default.yaml, trained on
# the default scenario alone), two epochs at a tenth of stage 1's rate then a third of it, with
# the plan-effect loss of stage 2. One thread: the baselines train beside it.
#   epgsim generate scenarios/families/default.yaml --out data/train_family --episodes 120 --workers 2 --seed 1000
#   epgsim train --data data/train_family --config configs/default_family.yaml --init default --out data/models/default_family.pt
batch_size: 128
lr: 0.0003
epochs: 2
lr_milestones: [1]
lr_gamma: 0.3
val_fraction: 0.1
patience: 2
hidden: 32
threads: 1
seed: 0
pair_loss_weight: 0.25
pair_groups: 8
model: epg_mgcn_plan_decoder
lateral_scale: 10.0
