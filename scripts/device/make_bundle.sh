#!/usr/bin/env bash
# Pack what the offline GPU machine lacks into parts that each fit one device call (64 MiB with the tree):
#   .dev/s1-s3       the Python packages that ../shared/gpu/fetch_device_wheels.sh downloaded, unzipped (warp's
#                    tests and examples dropped) and xz-compressed: 187 MB of wheels -> 123 MB, in three parts
#                    (two no longer fit once the tree passed ~3 MB)
#   .dev/l1 .dev/l2  the motion library runs/motion/cmu.npz (94 MB for ../shared/motions/cmu), if present
#   bash ../shared/gpu/fetch_device_wheels.sh && bash scripts/device/make_bundle.sh
# Then, back to back on one held machine, one part per call (carry [".dev/s1"] with command `true`, ...), the
# last call starting with `bash scripts/device/gpu_session.sh unpack && ...` (see gpu_session.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
[ -f .dev/wp1/NAME ] || { echo "run ../shared/gpu/fetch_device_wheels.sh first" >&2; exit 2; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
whl="$tmp/$(cat .dev/wp1/NAME)"
cat .dev/wp1/part_00 .dev/wp2/part_01 .dev/wp3/part_02 > "$whl"
mkdir -p "$tmp/site"
for w in "$whl" .dev/whl/*.whl; do unzip -q -o "$w" -d "$tmp/site"; done
rm -rf "$tmp/site/warp/examples" "$tmp/site/warp/tests"
find "$tmp/site" -name __pycache__ -prune -exec rm -rf {} +
echo "compressing $(du -sh "$tmp/site" | cut -f1) of packages (a few minutes)"
tar cf - -C "$tmp" site | xz -T0 -6 > "$tmp/site.tar.xz"
rm -rf .dev/s[0-9]* .dev/l[0-9]*
mkdir -p .dev/s1 .dev/s2 .dev/s3
split -n 3 -d "$tmp/site.tar.xz" "$tmp/spart_" && mv "$tmp/spart_00" .dev/s1/ && mv "$tmp/spart_01" .dev/s2/ && mv "$tmp/spart_02" .dev/s3/
if [ -f runs/motion/cmu.npz ]; then
  mkdir -p .dev/l1 .dev/l2
  split -n 2 -d runs/motion/cmu.npz "$tmp/lpart_" && mv "$tmp/lpart_00" .dev/l1/ && mv "$tmp/lpart_01" .dev/l2/
fi
du -sh .dev/s[0-9]* .dev/l[0-9]* 2>/dev/null
