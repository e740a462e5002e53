#!/usr/bin/env python3
"""Evaluate a tracker: see `python scripts/eval_track.py --help`."""

import sys

from nap_newton.cli.eval_track import main

if __name__ == "__main__":
    sys.exit(main())
