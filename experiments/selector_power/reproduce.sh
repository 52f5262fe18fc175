#!/usr/bin/env bash
# The 20-seed measurement of plan.txt (2026-12-17): the shipped default and the guided,
# lateral-scale-10 checkpoint (results/benchmarks/guided_lateral/, copied to data/models/guided_lat10.pt)
# on seeds 131-150, then the analysis fixed in plan.txt.
set -euo pipefail
E=.venv/bin/epgsim; P=results/benchmarks/selector_power; EX=experiments/selector_power
S=131,132,133,134,135,136,137,138,139,140,141,142,143,144,145,146,147,148,149,150
$E seeds scenarios/us101_onramp.yaml --seeds $S --out data/power_default
$E seeds experiments/guided_lateral/us101_onramp_guided_lat10.yaml --seeds $S --out data/power_guided
.venv/bin/python $EX/analyse.py default=data/power_default guided=data/power_guided > $P/analysis.txt
for n in default guided; do
  .venv/bin/python experiments/closed_loop/closed_loop_events.py data/power_$n > $P/events_$n.txt
  cp data/power_$n/selectors.json $P/selectors_$n.json
done
# safety state for state (every selector's choice at every state any selector reached)
for n in default guided; do
  .venv/bin/python experiments/closed_loop/safety_all_states.py data/power_$n > $P/safety_all_states_$n.txt
done
# the paired design (plan.txt's addition): both checkpoints judged at the same states, seeds 151-160
.venv/bin/python $EX/paired.py results/benchmarks/guided_lateral/guided_lat10.pt 151,152,153,154,155,156,157,158,159,160 \
  > $P/paired_guided_151-160.txt
# plan_glp.txt: the shipped default since commit 9a3f73a (light_pair s552) on the same seeds
$E seeds scenarios/us101_onramp.yaml --seeds $S --out data/power_glp
.venv/bin/python $EX/analyse.py default=data/power_default guided=data/power_guided glp=data/power_glp > $P/analysis_glp.txt
.venv/bin/python experiments/closed_loop/closed_loop_events.py data/power_glp > $P/events_glp.txt
.venv/bin/python experiments/closed_loop/safety_all_states.py data/power_glp > $P/safety_all_states_glp.txt
cp data/power_glp/selectors.json $P/selectors_glp.json
