# The shipped default checkpoint (epgsim/checkpoints/default.pt): the train.yaml settings with
# twice the data and one more epoch, as far as this session's CPU budget went.
batch_size: 128
lr: 0.001
epochs: 5
lr_milestones: [4]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 1
seed: 0
max_windows: 80000
