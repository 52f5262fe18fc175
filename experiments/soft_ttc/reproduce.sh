#!/usr/bin/env bash
# The soft-TTC-margin experiment (2026-12-14; docs/experiments.md, "Does a soft TTC margin help selection?").
# The default scenario's seeds 101-105 are results/seeds_default/selectors.json.
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/soft_ttc; T=$(mktemp -d)
$E seeds scenarios/us101_onramp.yaml --seeds 106,107,108,109,110 --out $T/default_106 && cp $T/default_106/selectors.json $D/default_seeds106-110.json
$E seeds experiments/soft_ttc/us101_onramp_soft_ttc.yaml --seeds 101,102,103,104,105 --out $T/soft_101 && cp $T/soft_101/selectors.json $D/soft3_seeds101-105.json
$E seeds experiments/soft_ttc/us101_onramp_soft_ttc.yaml --seeds 106,107,108,109,110 --out $T/soft_106 && cp $T/soft_106/selectors.json $D/soft3_seeds106-110.json
