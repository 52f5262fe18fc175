# A lighter family fine-tune (experiments/family/README.md, candidate 2): one epoch at the
# previous default's stage-2 rate, with the plan-effect loss, so that the weights stay closer to
# the previous default (which candidate 1, configs/default_family.yaml, moved off its own road).
#   epgsim train --data data/train_family --config configs/default_family_light.yaml --init data/models/default_previous.pt --out data/models/default_family_light.pt
batch_size: 128
lr: 0.0001
epochs: 1
lr_milestones: [1]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 2
seed: 0
pair_loss_weight: 0.25
pair_groups: 8
model: epg_mgcn_plan_decoder
lateral_scale: 10.0
