# The plan-kind experiment (adoption_rule.txt beside this file): exactly the default's training
# settings (configs/four_epochs.yaml) for the model epg_mgcn_plan_kind.
model: epg_mgcn_plan_kind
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
