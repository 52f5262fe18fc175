# Probe (2026-12-17): the guided decoder, from scratch on 30 episodes of the library-branch set, 2 epochs, lateral
# inputs x10 (ModelConfig.lateral_scale). Tuning only: judged on the closed-loop decisions of
# seeds 121-123, never on a rule's seeds.
model: epg_mgcn_plan_decoder
batch_size: 128
lr: 0.001
epochs: 2
lr_milestones: [2]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 2
seed: 0
max_episodes: 30
lateral_scale: 10.0
