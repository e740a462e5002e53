#!/usr/bin/env python3
"""A compact checkpoint (fp16 weights, no optimizer): see `python scripts/export_checkpoint.py --help`."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # runs from a clone without an install

from nap_newton.cli.export import main

if __name__ == "__main__":
    sys.exit(main())
