#!/usr/bin/env bash
# The far-lane entrant check's experiment (2026-12-17; rule: adoption_rule.txt, written first).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/entrant_check; P=.venv/bin/python; EX=experiments/entrant_check
HELD=111,112,113,114,115,116,117,118,119,120
$E seeds scenarios/us101_onramp.yaml --seeds $HELD --out data/entrant_off_heldout | tee $D/heldout_off.txt
$E seeds $EX/us101_onramp_entrant.yaml --seeds $HELD --out data/entrant_on_heldout | tee $D/heldout_on.txt
$E seeds $EX/us101_onramp_entrant.yaml --seeds 101,102,103,104,105 --out data/entrant_on_dev | tee $D/development_on.txt
for arm in off_heldout on_heldout on_dev; do
  cp data/entrant_$arm/selectors.json $D/selectors_$arm.json
  $P experiments/closed_loop/safety_all_states.py data/entrant_$arm > $D/safety_all_states_$arm.txt
done
