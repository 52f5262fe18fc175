#!/usr/bin/env bash
# The family fine-tune (experiments/family/README.md): data, the candidates and the baselines, the matrix.
# After it: cp data/models/default_family.pt epgsim/checkpoints/family.pt (the shipped `family`).
set -euo pipefail
cd "$(dirname "$0")/../.."
E=.venv/bin/epgsim
mkdir -p data/models
cp -n epgsim/checkpoints/default.pt data/models/default_previous.pt  # before adoption: the previous default
$E generate scenarios/families/default.yaml --out data/train_family --episodes 120 --workers 2 --seed 1000
$E train --data data/train_family --config configs/default_family.yaml --init data/models/default_previous.pt --out data/models/default_family.pt &
$E train --data data/train_family --config configs/family_baselines.yaml --model no_plan --out data/models/no_plan_family.pt
$E train --data data/train_family --config configs/family_baselines.yaml --model vlstm --out data/models/vlstm_family.pt
wait
$E train --data data/train_family --config configs/default_family_light.yaml --init data/models/default_previous.pt --out data/models/default_family_light.pt
$E bench accuracy --checkpoint epg_mgcn_previous=data/models/default_previous.pt \
  --checkpoint epg_mgcn_family=data/models/default_family.pt --checkpoint epg_mgcn_family_light=data/models/default_family_light.pt \
  --checkpoint no_plan=data/models/no_plan_family.pt \
  --checkpoint vlstm=data/models/vlstm_family.pt --workers 1 \
  --json results/bench/accuracy_matrix.json --markdown results/benchmarks/accuracy_matrix.md
