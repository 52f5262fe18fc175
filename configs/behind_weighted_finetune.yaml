# Experiment (session 5): fine-tune the default checkpoint on the default training set with
# the loss of the neighbours behind the ego in planned windows weighted x4
# (`planned_behind_weight`), to ask the model for the plan effect on the followers.
# One epoch at lr 3e-4 from the default's weights (`epgsim train --init`).
batch_size: 128
lr: 0.0003
epochs: 1
lr_milestones: [1]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 2
seed: 0
planned_behind_weight: 4.0
