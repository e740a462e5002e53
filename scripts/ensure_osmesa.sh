#!/usr/bin/env bash
# Headless rendering (MuJoCo's renderer through OSMesa) needs one system library: install it when this runs as
# root with apt, else warn. Sourced by test.sh and quickstart.sh; never fails (the caller says what goes without).
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
if ! ldconfig -p | grep libOSMesa >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    { apt-get update -qq && apt-get install -y -qq libosmesa6 >/dev/null; } \
      || echo "warning: installing libosmesa6 failed; headless rendering will not work" >&2
  else
    echo "warning: libOSMesa is missing (sudo apt-get install libosmesa6); headless rendering will not work" >&2
  fi
fi
