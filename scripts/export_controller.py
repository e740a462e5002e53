#!/usr/bin/env python3
"""See `python scripts/export_controller.py --help` (the code lives in nap_newton/cli/)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runs from a clone without an install

from nap_newton.cli.export_controller import main

if __name__ == "__main__":
    sys.exit(main())
