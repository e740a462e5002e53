#!/usr/bin/env bash
# Rehearse a device window on this CPU, so that a bundle that cannot run is found here and not in the first command
# of a window: a clean clone of this checkout with only the bundle (.dev/b1 .. .dev/bN of make_bundle.sh), a Python
# 3.12 venv with just what the device machine has (docs/data.md: torch, numpy, scipy, onnx, tensorboard, pyyaml,
# and the small packages that rsl-rl and mujoco-warp imported there on 2026-12-17: cloudpickle, absl-py, etils...), then
# one device call per STAGE, as a window makes them: `gpu_session.sh run:STAGE` on the CPU (unpack, motion library
# from the carried motion files, the stage trained for 2 iterations at 8 worlds from the committed checkpoints,
# exported and packed into a fresh OUT), then `chain.py land OUT` and a commit in the clone, so that the next call
# reads what the last one brought back. Ends with the clone's `chain.py status`. About 10 minutes a stage on 2 cores.
# --eval: then `chain.py eval STAGE --device cpu` of each, as this machine evaluates after a window, at 200
# episodes and worlds at most (200 x 32 samples, like 1000 x 32, is no multiple of NaP's 4096 mini-batch: the
# evaluation's world count differs from the training's); ~10 more minutes a stage.
#   bash scripts/device/rehearse.sh [--eval] [STAGE ...]   (default: chain.py's next stage; e.g. distill prior goal)
#   PYTHON312=/path/to/python3.12 REHEARSAL_VENV=/path/to/venv REHEARSAL_DIR=/tmp/r bash scripts/device/rehearse.sh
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
evaluate=""; [ "${1:-}" = "--eval" ] && { evaluate=1; shift; }
stages=("$@")
[ ${#stages[@]} -gt 0 ] || stages=("$(python scripts/chain.py status | sed -n 's/^next: \([a-z_]*\).*/\1/p')")
known=" $(python - <<'PY'
import yaml
print(" ".join(yaml.safe_load(open("rsl_configs/chain.yaml"))["stages"]))
PY
) "
for s in "${stages[@]}"; do
  [[ "$known" == *" $s "* ]] || { echo "unknown stage '$s' (rsl_configs/chain.yaml:$known)" >&2; exit 2; }
done
work=$(realpath -m "${REHEARSAL_DIR:-/tmp/nap_rehearsal}")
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
# the short clips only (38 turns, starts and stops, none over 23 s): the dataset's three passes step every world
# until the longest clip ends, ~2 steps/s at 152 worlds on 2 cores (the shipped subset's 44 s clips: ~30 minutes)
cfg["subset"] = ["turn", "start/stop"]
# a 2-iteration student falls within a second, and the dataset keeps only the clips it tracks to their end: a
# forgiving termination lets the prior's call collect from it (as tests/test_chain.py does)
forgiving = {"task": {"max_error": 10.0}, "env": {"termination": {"fall_height": 0.0}}}
cfg["stages"]["distill"].setdefault("overrides", {}).update(forgiving)
for st in cfg["stages"].values():  # --eval: the evaluations at 200 episodes and worlds at most
    for key in ("episodes", "num_envs"):
        if key in st.get("eval", {}):
            st["eval"][key] = min(st["eval"][key], 200)
yaml.safe_dump(cfg, open("rehearsal_chain.yaml", "w"), sort_keys=False)
PY
git config user.email rehearsal@localhost && git config user.name rehearsal
for i in "${!stages[@]}"; do  # one device call each: a fresh OUT, the tree and its ignored outputs kept
  stage=${stages[$i]} out="$work/out/$((i + 1))-${stages[$i]}"
  echo "[rehearsal] call $((i + 1)) of ${#stages[@]}: gpu_session.sh run:$stage"
  PATH="$venv/bin:$PATH" OUT="$out" DEVICE=cpu CHAIN=rehearsal_chain.yaml CHAIN_ARGS="--no-eval" \
    bash scripts/device/gpu_session.sh "run:$stage" 30
  ls -l "$out"
  # back on this machine: land what came back and commit it, as after a device call
  PYTHONPATH=. python scripts/chain.py land "$out"
  git add checkpoints docs/results && git commit -qm "rehearsal: $stage landed" && git log --oneline -1 --stat | tail -n +2
done
if [ -n "$evaluate" ]; then  # on this machine afterwards, from the committed files
  for stage in "${stages[@]}"; do
    echo "[rehearsal] evaluating $stage on the CPU"
    PYTHONPATH=. python scripts/chain.py eval "$stage" --config rehearsal_chain.yaml --device cpu 2>&1 \
      | grep -v '^Module\|^Warp'
  done
fi
PYTHONPATH=. python scripts/chain.py status --config rehearsal_chain.yaml
echo "rehearsal of ${stages[*]}: passed (what came back is in $work/out)"
