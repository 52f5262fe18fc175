# Training settings of the shipped default checkpoint (epgsim/checkpoints/default.pt): every
# window of the default training set, 4 epochs, one training alone on the machine, both cores.
# Adam, lr 1e-3, batch 128, step decay x0.1 after epoch 2. The same as train_full.yaml but for
# the thread count (train_full.yaml trains two models side by side, one thread each).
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
