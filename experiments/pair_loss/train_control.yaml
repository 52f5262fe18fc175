# Pair-loss experiment (2026-12-17, adoption_rule.txt beside this file): one more epoch from
# data/models/epg_mgcn_b5.pt on data/train_us101_b5 at lr 1e-4 (`epgsim train --init`), with
# the plan-effect loss weighted 0.0 (0: the ADE loss alone, the control). Seed 0 as the b5
# model's, so that the validation split by episode is the same.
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
pair_loss_weight: 0.0
pair_groups: 8
