# The shipped default checkpoint (epgsim/checkpoints/default.pt), stage 2 of 2: from stage 1's
# weights (configs/default_stage1.yaml, `--init`), 552 optimiser steps (max_steps) on the
# library-branch data (data/train_us101_lib) at lr 1e-4 with the plan-effect loss at weight 0.25,
# a snapshot every 92 steps. The run's own checkpoint (step 552) is the shipped one (adopted
# 2026-12-17, commit 9a3f73a; experiments/light_pair/). Data and commands: configs/README.md.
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
max_steps: 552
snapshot_every: 92
