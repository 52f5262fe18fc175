# Stage 1 of the guided-decoder, lateral-scale-10 candidate (adoption_rule.txt): the default's stage 1
# (results/benchmarks/train_default.yaml) with the candidate's model.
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
