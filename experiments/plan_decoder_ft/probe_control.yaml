# Probe control (2026-12-17): the shipped default, unchanged model,
# fine-tuned with the plan-effect loss on a subsample of the library-branch set. Tuning only:
# judged on the closed-loop decisions of seeds 121-123, never on the rule's seeds.
model: epg_mgcn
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
max_episodes: 30
