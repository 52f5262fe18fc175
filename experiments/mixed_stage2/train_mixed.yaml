# The guided candidate's stage 2 with the ADE loss on stage 1's own data (data/train_us101_b5,
# the --data) and the plan-effect loss on the library branches' decision groups (pair_data):
# plan.txt. Otherwise short_stage2/train_stage2_short.yaml; 1,104 steps, a snapshot every 184.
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
pair_data: data/train_us101_lib
model: epg_mgcn_plan_decoder
lateral_scale: 10.0
max_steps: 1104
snapshot_every: 184
