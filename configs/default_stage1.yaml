# The shipped default checkpoint, stage 1 of 2: EPG-MGCN with the guided decoder
# (epg_mgcn_plan_decoder) and lateral inputs at lane scale (lateral_scale 10), from scratch, every
# window of the five-branch data (data/train_us101_b5) for 4 epochs, lr 1e-3 x0.1 after epoch 2,
# both cores. Stage 2: configs/default.yaml. Data and commands: configs/README.md.
batch_size: 128
lr: 0.001
epochs: 4
lr_milestones: [2]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 2
seed: 0
model: epg_mgcn_plan_decoder
lateral_scale: 10.0
