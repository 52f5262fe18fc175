# Stage 2 of the candidate (adoption_rule.txt): the default's stage 2 (experiments/pair_loss/train_pair.yaml)
# with the candidate's model, from stage 1.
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
pair_loss_weight: 1.0
pair_groups: 8
model: epg_mgcn_plan_decoder
lateral_scale: 10.0
