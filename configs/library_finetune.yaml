# Fine-tuning the default checkpoint on counterfactual pairs played with the closed loop's own
# plans (data/train_us101_library, from results/benchmarks/us101_library_branches.yaml):
# started from epgsim/checkpoints/default.pt (--init), a lower learning rate, both cores.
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
