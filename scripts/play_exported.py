#!/usr/bin/env python3
"""See `python scripts/play_exported.py --help` (the code lives in nap_newton/cli/play_exported.py)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runs from a clone without an install

from nap_newton.cli.play_exported import main

if __name__ == "__main__":
    sys.exit(main())
