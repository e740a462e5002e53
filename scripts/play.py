#!/usr/bin/env python3
"""Play a checkpoint: see `python scripts/play.py --help`."""

import sys

from nap_newton.cli.play import main

if __name__ == "__main__":
    sys.exit(main())
