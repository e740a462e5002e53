#!/usr/bin/env bash
# Install and run the main job on its embedded default: a short CPU training run of the `stand` task
# (16 worlds, 50 PPO iterations, a few minutes), then 20 evaluation episodes of the result.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install -q torch==2.13.0
python3 -m pip install -q -e .
run="runs/stand/quickstart"
rm -rf "$run"  # the quickstart owns this folder; every run starts it afresh
python3 scripts/train.py --task stand --run-dir "$run" --max-minutes 15
python3 scripts/play.py --task stand --checkpoint "$run" --episodes 20
