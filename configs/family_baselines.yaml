# The accuracy matrix's baselines (V-LSTM, the no-plan graph model) trained from scratch on the
# family data, one thread each (they train side by side):
#   epgsim train --data data/train_family --config configs/family_baselines.yaml --model no_plan --out data/models/no_plan_family.pt
#   epgsim train --data data/train_family --config configs/family_baselines.yaml --model vlstm --out data/models/vlstm_family.pt
batch_size: 128
lr: 0.001
epochs: 3
lr_milestones: [2]
lr_gamma: 0.1
val_fraction: 0.1
patience: 2
hidden: 32
threads: 1
seed: 0
