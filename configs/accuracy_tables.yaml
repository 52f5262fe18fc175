# What results/benchmarks/accuracy.md and accuracy.json show: read by `epgsim tables DIR`
# (`--sections` defaults to this file; `python -m epgsim.predict.tables table DIR` alike;
# epgsim.predict.tables.Sections). Written by hand. File names are relative to DIR
# (results/benchmarks); a section whose files are missing is left out.
# The test-set sections merge their files in order, a later file's model replacing an earlier
# one of the same name: the shipped models' sections take V-LSTM from the v3 files and the
# default and no-plan from their own (results/README.md says which command wrote each file).

intro: |
  `epg_mgcn` is the shipped default in the first sections (adopted 2026-12-17, commit 9a3f73a: the
  guided decoder with lateral inputs at lane scale, 4 epochs on the five-branch data, then 552 steps
  with the plan-effect loss at weight 0.25 on library-branch data; configs/README.md),
  `epg_mgcn_pair_lib` the default before it (commit 3ae7592; the paper's decoder; its second stage a
  whole epoch at weight 1), `epg_mgcn_pair_b5` that with its epoch on the five-branch data,
  `epg_mgcn_v3data` the v3-data default (commit 90fc8bc; v3 data, one branch per decision),
  `epg_mgcn_v2data` the first, v2-data default (commit 7518f53). In the shipped sections no_plan is
  trained through the two stages of the pair-library default (experiments/same_data/) and vlstm on
  the v3 data; in the v3 sections both baselines are the v3 data's.

  The real US-101 excerpts (`../shared/data/ngsim_us101_dev`) are split by file (`python -m
  epgsim.predict.tables split-ngsim`): the distinct files (by content hash) in name order, alternately
  to the fine-tune half (the 1st, 3rd, ...) and the test half; no scene is in both. Zero-shot rows are
  trained on synthetic data only; fine-tuned rows start from their zero-shot checkpoint and train on
  the fine-tune half (`--init`, configs/ablation_and_ngsim_finetune.yaml's settings, or
  configs/default_ngsim_finetune.yaml for the shipped default's model, 6 epochs, early-stopped on
  10% of its windows).

# the models shown, in this order
rows: [cv, vlstm, vlstm_finetuned, no_plan, no_plan_finetuned, epg_mgcn, epg_mgcn_pair_lib, epg_mgcn_pair_b5,
       epg_mgcn_v3data, epg_mgcn_v2data, epg_mgcn_finetuned]

# the ablation rows and their components
components:
  A1: "G^D"
  A2: "+G^V"
  A3: "+G^P"
  A4: "+G^C"
  A5: "+planning-guided prediction"
  A6: "+category-specific GRU (full)"

test_sets:
  - key: synthetic_default
    files: [eval_synthetic_v3.json, eval_synthetic_default.json]
    title: "Synthetic test set, v3 data (us101_onramp, seeds never used in training): the shipped models"
  - key: ngsim_default
    files: [eval_ngsim_v3.json, eval_ngsim_default.json]
    title: "Real NGSIM US-101 excerpts, test half (5 distinct scenes): the shipped models"
  - key: ngsim_finetuned
    files: [ngsim_finetune_baselines/eval_ngsim.json]
    title: >-
      Real NGSIM US-101 test half: the baselines and the shipped default, zero-shot and fine-tuned on
      the other half (2026-12-17; V-LSTM retrained with the v3 command of experiments/accuracy/reproduce.sh,
      its v3 checkpoint not kept; experiments/ngsim_finetune_baselines/reproduce.sh)
  - key: synthetic_v3
    files: [eval_synthetic_v3.json]
    title: "Synthetic test set, v3 data: the v3 models (the v3-data default, commit 90fc8bc, as epg_mgcn)"
  - key: ngsim_v3
    files: [eval_ngsim_v3.json]
    title: "Real NGSIM US-101 test half: the v3 models (the v3-data default, commit 90fc8bc, as epg_mgcn)"
  - key: synthetic
    files: [eval_synthetic.json]
    title: "v2 data (up to commit 7518f53, 2026-12-14): synthetic test set, the v2 models"
  - key: ngsim
    files: [eval_ngsim.json]
    title: "v2 models on the real NGSIM US-101 test half"

plan_signal:
  - {key: plan_signal_v3, file: plan_signal_v3.json, label: v3}
  - {key: plan_signal, file: plan_signal.json, label: v2}

finetuned_ablations:
  - key: ablation_ngsim
    file: ablation_ngsim/eval_ablation_ngsim.json
    title: "Ablation on the real NGSIM US-101 test half (v3 rows retrained on 2026-12-17; experiments/ablation_ngsim/reproduce.sh)"
    text: >-
      zero-shot, and fine-tuned on the other half as the default was. The last two columns: the same
      retrained rows on the v3 synthetic test set (`ablation_ngsim/eval_ablation_v3_retrained.json`), and
      the first v3 checkpoints of the same command (2026-12-14) there (`eval_ablation_v3.json`).
    columns:
      - {header: "v3 synthetic ADE", file: ablation_ngsim/eval_ablation_v3_retrained.json}
      - {header: "2026-12-14's", file: eval_ablation_v3.json}

ablations:
  - key: ablation_v3
    file: eval_ablation_v3.json
    title: "Ablation (v3 synthetic test set, v3 models: 15,000 windows x 3 epochs)"
  - key: ablation
    file: eval_ablation.json
    title: "Ablation (v2 synthetic test set, v2 models: 15,000 windows x 3 epochs)"

# the checkpoint whose training record closes the tables (default: the shipped one)
training_checkpoint: default
