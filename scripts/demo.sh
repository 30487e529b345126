#!/usr/bin/env bash
# Set up (runtime only, no PyTorch) and run the demo: the whole cell on the embedded default scenario
# (task 2: worker + Panda pick-and-place, simulated devices -> parsers -> localizer -> safety monitor ->
# simulated Panda, everything recorded to MCAP), then every estimator on the real UTIL recording
# (../shared/datasets, when present) as a table.
set -euo pipefail
. "$(dirname "$0")/_venv.sh" "plots"
mkdir -p out
hrc-localizer run --scenario task2 --seed 1 --out out/task2.mcap --summary out/task2.json
hrc-localizer demo
