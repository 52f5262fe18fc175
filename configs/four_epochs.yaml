# Every window of a training set, 4 epochs, one training alone on the machine, both cores; Adam,
# lr 1e-3, batch 128, x0.1 after epoch 2. The v2- and v3-data defaults (v3: commit 90fc8bc) and their
# baselines, the five-branch model (experiments/branches5/), and the paper's model in the stage 1
# of every later default (configs/default_stage1.yaml is this with the shipped default's model).
# configs/four_epochs_one_thread.yaml: the same with one thread.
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
