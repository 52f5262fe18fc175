# Training settings of every row of results/benchmarks/accuracy.md (CPU budget of a 2-core
# machine: see README). Adam, lr 1e-3, batch 128, step decay x0.1.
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
