#!/usr/bin/env bash
# The braking-leader plan check (2026-12-14; the check: docs/closed_loop.md; the experiment: docs/experiments.md;
# the rule fixed before any run: adoption_rule.txt). The check is on in the default scenario
# (and by default in every scenario) since it was adopted; us101_onramp_no_braking.yaml is the
# default scenario with it off.
set -euo pipefail
E=.venv/bin/epgsim; D=results/benchmarks/braking_check; T=$(mktemp -d); EX=experiments/braking_check
# development seeds: off, on (the adopted default: results/seeds_default/selectors.json is the same run)
$E seeds $EX/us101_onramp_no_braking.yaml --seeds 101,102,103,104,105 --out $T/off_101 && cp $T/off_101/selectors.json $D/off_seeds101-105.json
$E seeds scenarios/us101_onramp.yaml --seeds 101,102,103,104,105 --out $T/on_101 && cp $T/on_101/selectors.json $D/on_seeds101-105.json
# held-out seeds, off and on
$E seeds $EX/us101_onramp_no_braking.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out $T/off_111 && cp $T/off_111/selectors.json $D/off_seeds111-120.json
$E seeds scenarios/us101_onramp.yaml --seeds 111,112,113,114,115,116,117,118,119,120 --out $T/on_111 && cp $T/on_111/selectors.json $D/on_seeds111-120.json
.venv/bin/python $EX/compare.py $D/off_seeds101-105.json $D/on_seeds101-105.json > $D/development.txt
.venv/bin/python $EX/compare.py $D/off_seeds111-120.json $D/on_seeds111-120.json > $D/heldout.txt
.venv/bin/python $EX/diagnose_seed103.py > /dev/null  # the seed-103 diagnosis: $D/diagnose_seed103.json
