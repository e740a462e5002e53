#!/usr/bin/env bash
# Rehearse a device window on this CPU, so that a bundle that cannot run is found here and not in the first command
# of a window: a clean clone of this checkout with only the bundle (.dev/b1 .. .dev/bN of make_bundle.sh), a Python
# 3.12 venv with just what the device machine has (docs/data.md: torch, numpy, scipy, onnx, tensorboard, pyyaml,
# and the small packages that rsl-rl and mujoco-warp imported there on 2026-12-17: cloudpickle, absl-py, etils...), then
# `gpu_session.sh run:STAGE` on the CPU: unpack, motion library from the carried motion files, the stage trained for
# 2 iterations at 8 worlds from the committed checkpoints, exported and packed into OUT. About 10 minutes on 2 cores.
#   bash scripts/device/rehearse.sh [STAGE] [FOLDER]      (default: chain.py's next stage, /tmp/nap_rehearsal)
#   PYTHON312=/path/to/python3.12 REHEARSAL_VENV=/path/to/venv bash scripts/device/rehearse.sh
set -euo pipefail
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
cd "$(dirname "$0")/../.."
ls .dev/b1/bpart_* > /dev/null 2>&1 || { echo "no bundle in .dev/b1 ..: run scripts/device/make_bundle.sh" >&2; exit 2; }
py=${PYTHON312:-}
if [ -z "$py" ]; then  # the first Python 3.12 that runs (a pyenv shim may name one it will not run)
  for c in python3.12 "$HOME"/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12; do
    if "$c" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then py=$c; break; fi
  done
fi
[ -n "$py" ] || { echo "no python3.12 (the device's Python; its wheels are cp312): set PYTHON312" >&2; exit 2; }
stage=${1:-$(python scripts/chain.py status | sed -n 's/^next: \([a-z_]*\).*/\1/p')}
work=$(realpath -m "${2:-/tmp/nap_rehearsal}")
rm -rf "$work" && mkdir -p "$work"
git clone -q . "$work/tree"
mkdir -p "$work/tree/.dev" && cp -r .dev/b[0-9]* "$work/tree/.dev/"
venv=${REHEARSAL_VENV:-$HOME/.cache/nap_rehearsal_venv}  # kept between rehearsals: torch for 3.12 is GBs
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
  "$venv/bin/pip" install -q torch==2.13.0 numpy scipy onnx tensorboard pyyaml cloudpickle absl-py \
    "etils[epath]" glfw pyopengl websockets
fi
cd "$work/tree"
# the shipped plan at CPU sizes: every stage 2 iterations (PPO) or steps (prior) on 8 worlds
"$venv/bin/python" - <<'PY'
import yaml
cfg = yaml.safe_load(open("rsl_configs/chain.yaml"))
for st in cfg["stages"].values():
    st["iterations"] = 2
    if "num_envs" in st:
        st["num_envs"] = 8
yaml.safe_dump(cfg, open("rehearsal_chain.yaml", "w"), sort_keys=False)
PY
PATH="$venv/bin:$PATH" OUT="$work/out" DEVICE=cpu CHAIN=rehearsal_chain.yaml CHAIN_ARGS="--no-eval" \
  bash scripts/device/gpu_session.sh "run:$stage" 30
ls -l "$work/out"
echo "rehearsal of $stage: passed (what came back is in $work/out)"
