# An experiment, not adopted (experiments/accuracy/reproduce.sh): the v2-data default fine-tuned on
# counterfactual pairs played with the closed loop's own plans (data/train_us101_library, from
# experiments/accuracy/us101_library_branches.yaml), `--init`, lr 3e-4, both cores.
batch_size: 128
lr: 0.0003
epochs: 4
lr_milestones: [3]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 2
seed: 0
