#!/usr/bin/env bash
# The braking-leader plan check (session 8; README "The closed loop on the default scenario";
# the rule fixed before any run: adoption_rule.txt). Seeds 101-105 with the check off are
# results/seeds_default/selectors.json (the default scenario).
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/braking_check; T=$(mktemp -d)
# development seeds
$E seeds $D/us101_onramp_braking.yaml --seeds 101,102,103,104,105 --out $T/on_101 && cp $T/on_101/selectors.json $D/on_seeds101-105.json
# held-out seeds, check off and on
$E seeds scenarios/us101_onramp.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out $T/off_111 && cp $T/off_111/selectors.json $D/off_seeds111-120.json
$E seeds $D/us101_onramp_braking.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out $T/on_111 && cp $T/on_111/selectors.json $D/on_seeds111-120.json
python $D/compare.py $D/off_seeds111-120.json $D/on_seeds111-120.json > $D/heldout.txt
