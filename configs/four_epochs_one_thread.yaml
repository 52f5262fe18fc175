# configs/four_epochs.yaml with one thread: two trainings side by side on a 2-core machine (the
# v2-data no-plan and V-LSTM rows of results/benchmarks/accuracy.md, experiments/accuracy/reproduce.sh).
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
