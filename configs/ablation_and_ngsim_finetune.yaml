# The small budget of a 2-core CPU machine, one thread per training: the ablation rows A1-A6
# (`--max-windows 15000 --epochs 3`) and the NGSIM fine-tunes (`--init CKPT --epochs 6` on
# data/ngsim_dev/finetune) of results/benchmarks/accuracy.md. Adam, lr 1e-3, batch 128, x0.1 after epoch 3.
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
