# Training settings of the default checkpoint and of the main rows of
# results/benchmarks/accuracy.md: every window of the default training set, 4 epochs (the
# CPU budget of a 2-core machine, two models trained side by side, one thread each).
# Adam, lr 1e-3, batch 128, step decay x0.1 after epoch 2.
batch_size: 128
lr: 0.001
epochs: 4
lr_milestones: [2]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 1
seed: 0
