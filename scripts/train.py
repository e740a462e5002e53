#!/usr/bin/env python3
"""Train a task: see `python scripts/train.py --help`."""

import sys

from nap_newton.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
