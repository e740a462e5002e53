#!/usr/bin/env python3
"""Render motions, rollouts and trajectories: see `python scripts/render.py --help`."""

import sys

from nap_newton.cli.render import main

if __name__ == "__main__":
    sys.exit(main())
