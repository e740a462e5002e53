#!/usr/bin/env bash
# The parts of the bundle in .dev/b1 .. .dev/bN (make_bundle.sh), in the order that joins them into its one xz
# stream (by part name: bpart_00, bpart_01, ...). Sourced by make_bundle.sh (--resplit) and gpu_session.sh
# (unpack), so that both join the parts alike; run from the repository root.
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
bundle_parts() {
  (ls .dev/b[0-9]*/bpart_* 2>/dev/null || true) | awk -F/ '{print $NF, $0}' | sort | cut -d' ' -f2
}
