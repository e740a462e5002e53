#!/usr/bin/env bash
# Pack what the offline GPU machine lacks into parts that each fit one device call (64 MiB with the tree):
# the Python packages that ../shared/gpu/fetch_device_wheels.sh downloaded (unzipped, tests and examples of warp
# dropped, xz-compressed: 187 MB of wheels -> 123 MB) and, if present, the motion library runs/motion/cmu.npz.
#   bash ../shared/gpu/fetch_device_wheels.sh && bash scripts/device/make_bundle.sh
# Then, back to back on one held machine: carry [".dev/b1"] with command `true`, the same for b2 and b3, and
# carry [".dev/b4"] with `bash scripts/device/gpu_session.sh unpack && ...` (gpu_session.sh's header).
set -euo pipefail
cd "$(dirname "$0")/../.."
part_bytes=${PART_BYTES:-55000000}
[ -f .dev/wp1/NAME ] || { echo "run ../shared/gpu/fetch_device_wheels.sh first" >&2; exit 2; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
whl="$tmp/$(cat .dev/wp1/NAME)"
cat .dev/wp1/part_00 .dev/wp2/part_01 .dev/wp3/part_02 > "$whl"
mkdir -p "$tmp/site" "$tmp/bundle"
for w in "$whl" .dev/whl/*.whl; do unzip -q -o "$w" -d "$tmp/site"; done
rm -rf "$tmp/site/warp/examples" "$tmp/site/warp/tests"
find "$tmp/site" -name __pycache__ -prune -exec rm -rf {} +
echo "compressing $(du -sh "$tmp/site" | cut -f1) of packages (a few minutes)"
tar cf - -C "$tmp" site | xz -T0 -6 > "$tmp/bundle/site.tar.xz"
[ -f runs/motion/cmu.npz ] && cp runs/motion/cmu.npz "$tmp/bundle/"
tar cf "$tmp/bundle.tar" -C "$tmp/bundle" .
rm -rf .dev/b[0-9]*
split -b "$part_bytes" -d "$tmp/bundle.tar" "$tmp/bpart_"
i=1
for p in "$tmp"/bpart_*; do mkdir -p ".dev/b$i"; mv "$p" ".dev/b$i/"; i=$((i + 1)); done
du -sh .dev/b[0-9]*
