# The guided candidate's stage 2 (experiments/guided_lateral/train_stage2.yaml), stopped
# after 552 of its 1,835 steps (30%), with a snapshot every 92 steps (5%): plan.txt.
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
max_steps: 552
snapshot_every: 92
