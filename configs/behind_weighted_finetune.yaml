# An experiment, not adopted (2026-12-14; experiments/accuracy/reproduce.sh): the v2-data default
# fine-tuned on its own training set with the loss of the neighbours behind the ego in planned
# windows weighted x4 (`planned_behind_weight`), one epoch at lr 3e-4 (`--init`).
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
