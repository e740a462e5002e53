#!/usr/bin/env bash
# Pack what the offline GPU machine lacks into as few parts as fit one device call each (64 MiB with the tree):
# the Python packages that the workplace's wheel fetcher (WHEELS_SCRIPT) downloaded, unzipped, without what no run here
# imports (warp's tests and examples, newton's tests and examples, mujoco's experimental studio, headers, viewer and
# filament renderer: 490 -> ~400 MB),
# and, when MOTIONS names a folder, the raw motion files (the device builds the library from them on 16 cores:
# a 94 MB library travels as 45 MB of motion files), and .dev/wcache.tgz when precompile_kernels.py made one
# (the first command's ~140 s of CUDA compilation, done on this CPU). One xz stream, split into .dev/b1 .. .dev/bN, each part as
# large as the working tree leaves room for (the tree grows with the committed checkpoints; N follows).
#   MOTIONS=<motion folder> WHEELS_SCRIPT=<wheel fetcher> bash scripts/device/make_bundle.sh   (paths: docs/data.md)
# Then, back to back on one held machine, one part per call (carry [".dev/b1"] with command `true`, ...), the
# last call starting with `bash scripts/device/gpu_session.sh unpack && ...` (see gpu_session.sh).
# The parts are as large as the tree leaves room for: the committed checkpoints travel with every call (38 MiB of
# tree on 2026-12-21 left 24 MiB a call, 7 parts). With checkpoints/ moved aside while it packs and during the
# transfer calls, the parts are few and large, and the call that trains goes with the checkpoints back in place
# and no part (docs/chain.md, "The tree and the transfers").
#   bash scripts/device/make_bundle.sh --resplit   # the same stream in parts for the tree as it is now (seconds)
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
set -euo pipefail
cd "$(dirname "$0")/../.."
source scripts/device/bundle_parts.sh
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
split_for_tree() {
  # room per call: 64 MiB less the tree that travels with it (tracked and untracked, not ignored; a tracked file
  # moved aside does not count) and 1 MiB spare
  local tree room size parts i p
  tree=$(python3 -c "import os, subprocess as sp
names = sp.run(['git', 'ls-files', '-z', '--cached', '--others', '--exclude-standard'], capture_output=True, check=True)
print(sum(os.path.getsize(n) for n in names.stdout.decode().split('\0') if n and os.path.isfile(n)))")
  room=$(( 64 * 1048576 - tree - 1048576 ))
  if [ "$room" -lt 1048576 ]; then
    echo "the tree is $((tree / 1048576)) MiB: no room beside it in a 64 MiB call (docs/chain.md, \"The tree and the transfers\")" >&2
    exit 2
  fi
  size=$(stat -c %s "$tmp/bundle.tar.xz")
  parts=$(( (size + room - 1) / room ))
  rm -rf .dev/b[0-9]* .dev/s[0-9]* .dev/l[0-9]*
  split -n "$parts" -d "$tmp/bundle.tar.xz" "$tmp/bpart_"
  i=1; for p in "$tmp"/bpart_*; do mkdir -p ".dev/b$i"; mv "$p" ".dev/b$i/"; i=$((i + 1)); done
  echo "bundle $((size / 1048576)) MiB in $parts parts (tree $((tree / 1048576)) MiB, room $((room / 1048576)) MiB a call):"
  du -sh .dev/b[0-9]*
}
if [ "${1:-}" = "--resplit" ]; then
  parts=$(bundle_parts)
  [ -n "$parts" ] || { echo "no bundle in .dev/b*: make one first (without --resplit)" >&2; exit 2; }
  # shellcheck disable=SC2086
  cat $parts > "$tmp/bundle.tar.xz"
  split_for_tree
  exit 0
fi
if [ ! -f .dev/wp1/NAME ] && [ -n "${WHEELS_SCRIPT:-}" ]; then bash "$WHEELS_SCRIPT"; fi
[ -f .dev/wp1/NAME ] || { echo "no device wheels in .dev/: set WHEELS_SCRIPT to the wheel fetcher (docs/data.md)" >&2; exit 2; }
whl="$tmp/$(cat .dev/wp1/NAME)"
cat .dev/wp1/part_00 .dev/wp2/part_01 .dev/wp3/part_02 > "$whl"
mkdir -p "$tmp/pack/site"
for w in "$whl" .dev/whl/*.whl; do unzip -q -o "$w" -d "$tmp/pack/site"; done
rm -rf "$tmp"/pack/site/warp/{examples,tests} "$tmp"/pack/site/newton/{examples,tests} "$tmp/pack/site/mujoco/experimental"
# and mujoco's C headers, its interactive viewer and its filament renderer (imported only by mujoco.viewer and
# mujoco.mjrf; the headless renderer is _render): ~2 MB of the stream, what kept it from fitting 3 calls
rm -rf "$tmp/pack/site/mujoco/include" "$tmp"/pack/site/mujoco/_simulate*.so "$tmp"/pack/site/mujoco/_render_filament*.so
find "$tmp/pack/site" -name __pycache__ -prune -exec rm -rf {} +
if [ -n "${MOTIONS:-}" ]; then
  mkdir -p "$tmp/pack/motions" && cp -r "$MOTIONS" "$tmp/pack/motions/"
fi
# the GPU kernels compiled here ahead of time (scripts/device/precompile_kernels.py), when there are some: they
# unpack to .dev/wcache.tgz, which gpu_session.sh opens into the device's kernel cache
if [ -f .dev/wcache.tgz ]; then cp .dev/wcache.tgz "$tmp/pack/"; fi
echo "compressing $(du -sh "$tmp/pack" | cut -f1) (packages$([ -n "${MOTIONS:-}" ] && echo ", motion files"); a few minutes)"
tar cf - -C "$tmp/pack" . | xz -T0 -6 > "$tmp/bundle.tar.xz"
split_for_tree
