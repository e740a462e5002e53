#!/usr/bin/env bash
# Install the project with its dev tools and run lint, the layering contract and the test suite on the CPU (2 processes).
# torch comes first from `pip install torch==2.13.0`, a CPU build (otherwise pip pulls a multi-GB CUDA build).
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then sed -n '2,/^[^#]/{/^#/p}' "$0"; exit 0; fi
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/ensure_osmesa.sh  # headless rendering's system library; without it the rendering tests fail
python3 -m pip install -q torch==2.13.0
python3 -m pip install -q -e ".[dev]"
python3 -m ruff check .
python3 -m ruff format --check .  # the house format (pyproject's [tool.ruff]); `ruff format .` applies it
lint-imports  # the layering contract in pyproject.toml (docs/layout.md)
python3 -m pytest -n 2 -q
