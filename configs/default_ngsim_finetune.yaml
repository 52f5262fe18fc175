# The shipped default fine-tuned on the real US-101 fine-tune half (data/ngsim_dev/finetune;
# `--init default --epochs 6`): configs/ablation_and_ngsim_finetune.yaml with the default's model
# (epg_mgcn_plan_decoder, lateral_scale 10). Row epg_mgcn_finetuned of results/benchmarks/accuracy.md.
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
model: epg_mgcn_plan_decoder
lateral_scale: 10.0
