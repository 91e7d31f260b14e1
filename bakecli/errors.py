"""errors.py: the two kinds of failure bakecli reports, and their exit codes.

`InputError` is the user's to fix (a missing file, a bad option, a mesh with no
triangles): the CLI prints its message on one line and exits 2. `BakeFailed` is a bake
that ran but did not meet its own checks (too many rays missed, a memory estimate over
the limit): exit 1. Anything else is a bug and exits 1 with a traceback only at -vv.

SIGINT and SIGTERM are handled by `bakecli.interrupts` (exit 128 + the signal number:
130 for SIGINT, 143 for SIGTERM, the shell convention).
"""

from __future__ import annotations

from typing import Any

EXIT_OK = 0
EXIT_BAKE_FAILED = 1
EXIT_INPUT_ERROR = 2


def one_line(text: object) -> str:
    """`text` (a message from a library, which may span lines) as one line: its non-blank
    lines, stripped, joined by "; " (errors are reported on one line, see cli/main.py)."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


class BakeError(Exception):
    """Base class of the errors bakecli reports as one line."""

    exit_code = EXIT_BAKE_FAILED


class InputError(BakeError, ValueError):
    """Bad input: a file, mesh or option the user must fix (exit code 2)."""

    exit_code = EXIT_INPUT_ERROR

    def __init__(self, message: str, path: str | None = None) -> None:
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)


class BakeFailed(BakeError):
    """The bake ran but failed its own checks (exit code 1).

    stats : the failed bake's figures (`BakeResult.stats`: rays, misses, distances) when
        it got as far as casting rays, else None; ``bake --json`` prints them with the
        error.
    """

    exit_code = EXIT_BAKE_FAILED

    def __init__(self, message: str, stats: dict[str, Any] | None = None) -> None:
        self.stats = stats
        super().__init__(message)
