#!/bin/bash
# A same-seed chain on the CPU, tiny sizes: tracker, distillation, dataset, prior, stand, NaP far goal and its
# evaluation, latent PPO; for behaviour-preserving refactors: run it on the commit before and after and compare
# the "Mean ..." lines of the logs, the dataset arrays and the weights (docs/layout.md).
#   bash scripts/same_seed_chain.sh /tmp/before   (then, on the new commit: ... /tmp/after)
set -euo pipefail
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
cd "$(dirname "$0")/.."
O=$(realpath -m "${1:?usage: same_seed_chain.sh OUT_FOLDER}"); rm -rf "$O"; mkdir -p "$O"
export PYTHONHASHSEED=0
python - <<PY
import sys, pathlib
sys.path.insert(0, "tests")
from conftest import synthetic_library
synthetic_library(pathlib.Path("$O"))
PY
R=$(pwd)/rsl_configs
printf "base: $R/track.yaml\ntask:\n  motion_library: $O/lib.npz\n" > $O/track.yaml
python scripts/train.py --task track --config $O/track.yaml --num-envs 2 --max-iterations 2 --seed 3 --run-dir $O/teacher > $O/track.log 2>&1
printf "base: $R/distill.yaml\nnum_envs: 4\ntask:\n  motion_library: $O/lib.npz\n  perturb_fraction: 0.0\nrunner:\n  num_steps_per_env: 16\n  save_interval: 10\nalgorithm:\n  learning_rate: 1.0e-3\n" > $O/distill.yaml
python scripts/train.py --task distill --config $O/distill.yaml --num-envs 4 --max-iterations 2 --seed 3 --run-dir $O/latent --teacher $O/teacher > $O/distill.log 2>&1
printf "base: $O/distill.yaml\ntask:\n  max_error: 10.0\nenv:\n  termination:\n    fall_height: 0.0\n" > $O/collect.yaml
python scripts/collect_latent_dataset.py --latent $O/latent --out $O/data --config $O/collect.yaml --passes clean,noisy > $O/collect.log 2>&1
printf "preset: tiny\nwindow: 16\nstride: 8\nbatch_size: 8\nwarmup_steps: 2\nsave_every: 2\nlog_every: 1\n" > $O/prior.yaml
python scripts/train_prior.py --data $O/data --config $O/prior.yaml --steps 4 --run-dir $O/prior > $O/prior.log 2>&1
python scripts/train.py --task stand --num-envs 2 --max-iterations 2 --seed 3 --run-dir $O/stand > $O/stand.log 2>&1

printf "base: $R/nap_goal.yaml\naction:\n  prior: $O/prior\n  latent: $O/latent\n  chunk: 4\nrunner:\n  num_steps_per_env: 4\nactor:\n  hidden_dims: [64, 32, 32]\ncritic:\n  hidden_dims: [64, 32, 32]\n" > $O/nap.yaml
python scripts/train.py --task goal --config $O/nap.yaml --num-envs 3 --max-iterations 2 --seed 3 --run-dir $O/nap > $O/nap.log 2>&1
python scripts/play.py --task goal --config $O/nap.yaml --checkpoint $O/nap --episodes 3 --num-envs 3 --seed 3 --out $O/nap_eval.json > $O/play.log 2>&1
printf "base: $R/latent_goal.yaml\naction:\n  checkpoint: $O/latent\nrunner:\n  num_steps_per_env: 4\nactor:\n  hidden_dims: [32, 16]\ncritic:\n  hidden_dims: [32, 16]\n" > $O/lat.yaml
python scripts/train.py --task goal --config $O/lat.yaml --num-envs 2 --max-iterations 2 --seed 3 --run-dir $O/latgoal > $O/latgoal.log 2>&1
python scripts/eval_track.py --help > /dev/null
echo done
