"""How every command ends on a user's mistake (a missing or foreign file, a bad config value, a run folder in use):
one line on stderr naming it, exit code 2, no traceback. ``scripts/soak_cli.py`` holds every script to it."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

from nap_newton.rl.rundir import RunDirError

# ConfigError, LibraryError and MotionFormatError are ValueErrors; CheckpointError (rl/checkpoints.py) is one too
USER_ERRORS: tuple[type[BaseException], ...] = (FileNotFoundError, ValueError, RunDirError)


def is_user_error(error: BaseException) -> bool:
    """One of ``USER_ERRORS``, or a ``CheckpointError``: looked up only once something failed, so that a script's
    ``--help`` and its argument errors do not wait for torch (rl/checkpoints.py imports it; nothing can have raised
    its error before it was imported)."""
    if isinstance(error, USER_ERRORS):
        return True
    checkpoints = sys.modules.get("nap_newton.rl.checkpoints")
    return checkpoints is not None and isinstance(error, checkpoints.CheckpointError)


def error_exit(error: BaseException | str) -> int:
    """Print ``error: ...`` on stderr and return the exit code of a refused command (2)."""
    print(f"error: {error}", file=sys.stderr)
    return 2


def command(main: Callable[[list[str] | None], int]) -> Callable[[list[str] | None], int]:
    """A script's ``main``: the user's mistakes (``is_user_error``) end in ``error_exit``; anything else is a bug
    and keeps its traceback."""

    @functools.wraps(main)
    def run(argv: list[str] | None = None) -> int:
        try:
            return main(argv)
        except Exception as e:
            if is_user_error(e):
                return error_exit(e)
            raise

    return run
