#!/usr/bin/env bash
# The GPU work, one command per device call (the plan for one window: docs/chain.md; the data: docs/data.md).
#   bash scripts/device/gpu_session.sh STAGE [MINUTES]
# STAGE: unpack  -> join the bundle that travelled in parts (make_bundle.sh, .dev/b1 .. .dev/bN): the Python
#                   packages the machine lacks into .dev/site, the motion files into .dev/motions
#        warm    -> unpack, build the motion library from .dev/motions on every core while timing the simulator
#                   at 4096 and 8192 worlds, default and cheapest solver settings (compiles the kernels the
#                   stages use; docs/benchmarks.md); about 4 minutes
#        next    -> scripts/chain.py next: whatever stage of rsl_configs/chain.yaml is next, then the ones after it
#                   while they fit, within MINUTES (default 9.5, counted from this command's start: unpacking
#                   and the motion library included); <stage>.tgz of each comes back in $OUT
#        run:S   -> scripts/chain.py run S within MINUTES (e.g. run:goal)
#                   (CHAIN=other.yaml for another plan, DEVICE=cpu for a smoke test on the CPU)
#        bench   -> sim throughput 1024/4096/8192, the height-map cost at 4096, solver-setting variants at 4096
#                   (about 8 min with cold kernels; SIZES="4096" and VARIANTS="--iterations 10" shorten it)
#        stand   -> train `stand` for MINUTES (default 8), resuming runs/stand/gpu if it exists, then evaluate
#                   1000 episodes (EVAL_OUT, default $OUT/stand_eval.json) and record a rollout
# On this machine afterwards: `python scripts/chain.py land <files_at>` puts the stages' files in place; commit.
# (A stage that was sent back but not landed before the next call is landed again on the device by that call's
# chain.py, from runs/chain/sent/, and comes back in its output once more.)
# wcache.tgz (the kernel cache) comes back too: carry it as .dev/wcache.tgz next time.
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
set -euo pipefail
began_at=$(date +%s)  # MINUTES count from here: unpacking and the motion library are part of the command's limit
cd "$(dirname "$0")/../.."
source scripts/device/bundle_parts.sh
stage=${1:?stage: unpack | warm | next | run:STAGE | bench | stand}
minutes=${2:-}
out=${OUT:-/tmp/out}
mkdir -p "$out"
case "$stage" in unpack|warm|next|run:?*|bench|stand) ;;
  *) echo "unknown stage '$stage' (unpack | warm | next | run:STAGE | bench | stand)" >&2; exit 2 ;; esac
unpack() {
  # whatever has arrived of the bundle (make_bundle.sh: .dev/b1 .. .dev/bN, one xz stream in parts): the packages
  # into .dev/site, the motion files into .dev/motions
  local parts
  parts=$(bundle_parts)
  if [ -n "$parts" ]; then
    # shellcheck disable=SC2086
    cat $parts | python3 -c "import sys, tarfile; tarfile.open(fileobj=sys.stdin.buffer, mode='r|xz').extractall('.dev')"
    rm -rf .dev/b[0-9]*
  fi
  # a kernel cache brought along (precompile_kernels.py, or the tar of .dev/wcache a window sent back) saves most
  # of the ~140 s first compile
  if [ -f .dev/wcache.tgz ] && [ ! -d .dev/wcache ]; then tar xzf .dev/wcache.tgz -C .dev; fi
  echo "unpacked: packages $(du -sh .dev/site 2>/dev/null | cut -f1); motion files" \
    "$(du -sh .dev/motions 2>/dev/null | cut -f1); motion library $(du -h runs/motion/cmu.npz 2>/dev/null | cut -f1)"
}
if [ "$stage" = unpack ]; then unpack; exit 0; fi
case "$stage" in warm|next|run:*) unpack ;; esac
dev=${DEVICE:-cuda:0}; envs=${NUM_ENVS:-4096}; episodes=${EPISODES:-1000}  # overridable for a CPU smoke test
export PYTHONPATH="$PWD/.dev/site:$PWD" WARP_CACHE_PATH="$PWD/.dev/wcache" PYTHONUNBUFFERED=1
if [ -f .dev/wcache.tgz ] && [ ! -d .dev/wcache ]; then tar xzf .dev/wcache.tgz -C .dev; fi  # (bench, stand)
keep_run() {  # STAGE FILES...: the compact newest checkpoint and one archive of the small files
  local name=$1 run=runs/$1/gpu; shift
  [ -n "$watcher" ] && { kill "$watcher" 2>/dev/null || true; wait "$watcher" 2>/dev/null || true; }
  rm -f "$out/${name}_model.partial"
  python3 scripts/export_checkpoint.py "$run" --out "$out/${name}_model.pt"
  tar czf "$out/$name.tgz" "$@" "$run"/training.json "$run"/events.out.tfevents.* || true
}
# a safety net for a command stopped at its time limit (what is under $OUT still comes back): every 90 s the
# newest checkpoint of the stage is exported there (quietly; the last export at the end replaces it)
watcher=""
watch_run() {
  ( while sleep 90; do
      [ -d "runs/$1/gpu" ] && python3 scripts/export_checkpoint.py "runs/$1/gpu" --out "$out/$1_model.partial" \
        >/dev/null 2>&1 && mv "$out/$1_model.partial" "$out/$1_model.pt"
    done ) &
  watcher=$!
  trap 'kill $watcher 2>/dev/null || true' EXIT
}
[ "$stage" = stand ] && watch_run stand
library() {  # the motion library from the motion files that came along, on every core
  if [ ! -f runs/motion/cmu.npz ] && [ -d .dev/motions/cmu ]; then
    python3 scripts/build_motion_library.py .dev/motions/cmu --out runs/motion/cmu.npz 2>&1 | grep -v '^Module' \
      | tail -3
  fi
}
case "$stage" in
  warm)
    library > "$out/library.log" 2>&1 &
    lib=$!
    SIZES="4096 8192" VARIANTS="--iterations 10 --ls-iterations 5" NO_HEIGHTMAP=1 bash "$0" bench
    wait "$lib"; cat "$out/library.log" ;;
  next|run:*)
    library
    what=(next); [ "$stage" != next ] && what=(run "${stage#run:}")
    began=$(mktemp)  # the stage logs this command writes are the ones newer than this
    # CHAIN_ARGS: e.g. "--scale 0.6 --no-eval" for a short window (docs/chain.md)
    # shellcheck disable=SC2086
    python3 scripts/chain.py "${what[@]}" --config "${CHAIN:-rsl_configs/chain.yaml}" --minutes "${minutes:-9.5}" \
      --started "$began_at" --device "$dev" --out "$out" ${CHAIN_ARGS:-} 2>&1 \
      | tee "$out/chain.log" || rc=$?  # a failed stage still gets the lines below and the kernel cache packed
    # whether the kernels precompiled on the CPU (precompile_kernels.py) were found: Warp says per module, in the
    # stages' full logs (runs/chain/<stage>/stage.log; chain.log keeps only the progress lines)
    mapfile -t logs < <(find runs -name stage.log -newer "$began" 2>/dev/null)
    count() { cat "${logs[@]}" /dev/null | grep -c "load on device '${dev%%:*}.*($1)" || true; }
    echo "[gpu_session] Warp modules on $dev: $(count compiled) compiled here, $(count cached) from the kernel cache" \
      "(${#logs[@]} stage logs)" ;;
  bench)
    keep() { cp docs/results/sim_throughput.json docs/results/heightmap_cost.json docs/benchmarks.md "$out/" 2>/dev/null || true; }
    if [ -z "${NO_HEIGHTMAP:-}" ]; then
      python3 scripts/bench_heightmap.py --device "$dev" 2>&1 | grep -v '^Module' | tee "$out/bench_heightmap.log"; keep
    fi
    sizes=${SIZES-1024 4096 8192}  # empty: no default-settings sweep
    if [ -n "$sizes" ]; then
      # shellcheck disable=SC2086
      python3 scripts/bench_sim.py --device "$dev" --num-envs $sizes --steps 200 --repeats 3 2>&1 \
        | grep -v '^Module' | tee "$out/bench_sim.log"; keep
    fi
    # solver settings that trade accuracy for speed, at VARIANT_ENVS worlds (each row says what it used);
    # ';'-separated, empty for none
    IFS=';' read -ra variants <<< "${VARIANTS---iterations 10 --ls-iterations 5;--tolerance 1e-6;--jacobian dense;--contact-gap 0.02}"
    for variant in "${variants[@]}"; do
      # shellcheck disable=SC2086
      python3 scripts/bench_sim.py --device "$dev" --num-envs "${VARIANT_ENVS:-4096}" --steps 200 --repeats 3 $variant 2>&1 \
        | grep -v '^Module' | tee -a "$out/bench_sim.log"; keep
    done ;;
  stand)
    resume=(); [ -d runs/stand/gpu ] && resume=(--resume runs/stand/gpu)
    mkdir -p runs/stand
    python3 scripts/train.py --task stand --device "$dev" --num-envs "$envs" --max-iterations 100000 \
      --max-minutes "${minutes:-8}" --run-dir runs/stand/gpu "${resume[@]}" 2>&1 \
      | grep -E '^\[train\]|Mean episode length|Mean reward|Error|error' | tee runs/stand/stand_train.log | grep -v Mean || true
    # a smoke test on the CPU must not write docs/results/ (that holds evaluations of real checkpoints only)
    eval_out=${EVAL_OUT:-$out/stand_eval.json}
    python3 scripts/play.py --task stand --checkpoint runs/stand/gpu --device "$dev" --episodes "$episodes" \
      --num-envs "$episodes" --out "$eval_out" --record runs/stand/stand_rollout.npz \
      --record-seconds 6 2>&1 | grep -v '^Module' | tail -14 | tee runs/stand/stand_eval.log
    keep_run stand "$eval_out" runs/stand/stand_*.log runs/stand/stand_rollout.npz ;;
esac
tar czf "$out/wcache.tmp.tgz" -C .dev wcache 2>/dev/null && mv "$out/wcache.tmp.tgz" "$out/wcache.tgz" \
  || rm -f "$out/wcache.tmp.tgz"
exit "${rc:-0}"
