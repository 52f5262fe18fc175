# The NGSIM fine-tune row of the shipped default (results/benchmarks/train.yaml) for the
# light_pair model: the same settings, with its model's lateral scale.
batch_size: 128
lr: 0.001
epochs: 4
lr_milestones: [3]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 1
seed: 0
model: epg_mgcn_plan_decoder
lateral_scale: 10.0
