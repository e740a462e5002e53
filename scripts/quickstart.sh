#!/usr/bin/env bash
# Install and run the main job on its embedded default, on the CPU:
#  1. when the repository ships a trained far-goal NaP policy (checkpoints/goal, with the prior and latent model it
#     was trained with; when those were retrained since, the ones it was made from, out of git's history), play
#     it: 20 evaluation episodes of the paper's protocol and a GIF of it steering the character through three
#     waypoints (runs/quickstart/goal.gif); until then, say plainly that none ships yet;
#  2. show training working: a short run of the `stand` task (16 worlds, 50 PPO iterations, a few minutes) and
#     20 evaluation episodes of it.
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/ensure_osmesa.sh  # headless rendering's system library, for the GIF
python3 -m pip install -q torch==2.13.0
python3 -m pip install -q -e ".[render]"
out="runs/quickstart"
mkdir -p "$out"
if [ -f checkpoints/goal/model.pt ] && [ -f checkpoints/prior/model.pt ] && [ -f checkpoints/distill/model.pt ]; then
  echo "== the committed far-goal NaP policy (checkpoints/goal; how it was trained: checkpoints/goal/stage.json)"
  echo "   where it and the stages under it stand against their targets (docs/results.md has the figures):"
  python3 scripts/chain.py status | grep -E '^(distill|prior|goal) ' | sed 's/^/   /'
  # a window that retrains the latent model or the prior leaves the far goal stale (made from the files before
  # them) until a later one retrains it too: it is played with the files it was made from, out of git's history
  rm -rf "$out/inputs"
  if python3 scripts/chain.py inputs goal --out "$out/inputs" >"$out/inputs.log"; then
    sed -n 's/^\[chain\] goal: \(.*from commit.*\)/   retrained since, so played with the one it was made from: \1/p' \
      "$out/inputs.log"
    inputs=(--overlay "$out/inputs/action.yaml")
    python3 scripts/play.py --task goal --config checkpoints/goal/config.yaml --checkpoint checkpoints/goal/model.pt \
      --overlay rsl_configs/eval_goal.yaml "${inputs[@]}" --episodes 20 --num-envs 20 --out "$out/goal_eval.json" \
      | grep -E '"(success_rate|episodes|mean_length_s|jerk)"'
    python3 scripts/play.py --task goal --config checkpoints/goal/config.yaml --checkpoint checkpoints/goal/model.pt \
      "${inputs[@]}" --waypoints "3,0 3,3 0,3" --episodes 1 --num-envs 1 --record "$out/goal_walk.npz" \
      --record-seconds 12 >/dev/null
    if python3 scripts/render.py --trajectory "$out/goal_walk.npz" --out "$out/goal.gif"; then
      echo "== wrote $out/goal.gif (the committed policy steering the character through three waypoints, up to" \
        "12 s: the recording ends with the episode, at a fall; how far it gets: the success rate above," \
        "docs/results.md)"
    else  # the walk is recorded; only the picture is missing, so training still gets shown
      echo "== no GIF (the error above says why); the recorded walk is $out/goal_walk.npz (scripts/render.py)"
    fi
  else  # e.g. a shallow clone without the files a stale far goal was made from: training still gets shown
    echo "== the far goal is not played: the files it was trained with are not here (the error above says why)"
  fi
else
  echo "== no trained NaP checkpoint ships yet (checkpoints/goal is made by scripts/chain.py on a GPU: docs/chain.md)"
fi
run="$out/stand"
rm -rf "$run"  # the quickstart owns this folder; every run starts it afresh
echo "== training works: 'stand' on 16 CPU worlds"
python3 scripts/train.py --task stand --run-dir "$run" --max-minutes 15
python3 scripts/play.py --task stand --checkpoint "$run" --episodes 20
