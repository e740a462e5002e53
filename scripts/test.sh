#!/usr/bin/env bash
# Install the project with its dev tools and run lint + the test suite on the CPU (2 processes).
# torch comes first from `pip install torch==2.13.0`, a CPU build (otherwise pip pulls a multi-GB CUDA build).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install -q torch==2.13.0
python3 -m pip install -q -e ".[dev]"
python3 -m ruff check .
python3 -m pytest -n 2 -q
