"""How every command ends on a user's mistake (a missing or foreign file, a bad config value, a run folder in use):
one line on stderr naming it, exit code 2, no traceback. ``scripts/soak_cli.py`` holds every script to it."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

from nap_newton.rl.checkpoints import CheckpointError
from nap_newton.rl.rundir import RunDirError

# ConfigError, LibraryError and MotionFormatError are ValueErrors
USER_ERRORS: tuple[type[BaseException], ...] = (FileNotFoundError, ValueError, CheckpointError, RunDirError)


def error_exit(error: BaseException | str) -> int:
    """Print ``error: ...`` on stderr and return the exit code of a refused command (2)."""
    print(f"error: {error}", file=sys.stderr)
    return 2


def command(main: Callable[[list[str] | None], int]) -> Callable[[list[str] | None], int]:
    """A script's ``main``: the user's mistakes (``USER_ERRORS``) end in ``error_exit``; anything else is a bug
    and keeps its traceback."""

    @functools.wraps(main)
    def run(argv: list[str] | None = None) -> int:
        try:
            return main(argv)
        except USER_ERRORS as e:
            return error_exit(e)

    return run
