"""errors.py: the two kinds of failure bakecli reports, and their exit codes.

`InputError` is the user's to fix (a missing file, a bad option, a mesh with no
triangles): the CLI prints its message on one line and exits 2. `BakeFailed` is a bake
that ran but did not meet its own checks (too many rays missed, a memory estimate over
the limit): exit 1. Anything else is a bug and exits 1 with a traceback only at -vv.

SIGINT and SIGTERM are handled by `bakecli.interrupts` (exit 128 + the signal number:
130 for SIGINT, 143 for SIGTERM, the shell convention).
"""

from __future__ import annotations

import os
import unicodedata
from typing import Any

EXIT_OK = 0
EXIT_BAKE_FAILED = 1
EXIT_INPUT_ERROR = 2


def one_line(text: object) -> str:
    """`text` (a message from a library, which may span lines) as one line: its non-blank
    lines, stripped, joined by "; " (errors are reported on one line, see cli/main.py),
    what is left of control characters and undecodable bytes escaped (`shown`)."""
    return shown("; ".join(line.strip() for line in str(text).splitlines() if line.strip()))


#: Unicode categories `shown` escapes: control characters (C0, DEL, C1), surrogates
#: (undecodable bytes of a file name), line and paragraph separators (str.splitlines
#: splits at them).
_ESCAPED_CATEGORIES = frozenset(("Cc", "Cs", "Zl", "Zp"))
#: Bidirectional overrides and isolates: they reorder what a terminal shows after them.
_BIDI_CONTROLS = frozenset("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")
_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def shown(text: object) -> str:
    """`text` (a path, or a message that names paths) as printable text on one line:
    a byte of a file name that is not UTF-8 as ``\\xff``, newline, return and tab as
    ``\\n``, ``\\r``, ``\\t``, other control characters as ``\\x1b``, line separators and
    bidirectional controls as ``\\u2028``; everything else (spaces, non-ASCII letters,
    backslashes) unchanged."""
    text = os.fspath(text) if isinstance(text, os.PathLike) else text
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    text = str(text)
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if ch in _NAMED:
            out.append(_NAMED[ch])
        elif "\udc80" <= ch <= "\udcff":  # surrogateescape: the byte it stands for
            out.append(f"\\x{ord(ch) - 0xdc00:02x}")
        elif unicodedata.category(ch) in _ESCAPED_CATEGORIES or ch in _BIDI_CONTROLS:
            out.append(f"\\x{ord(ch):02x}" if ord(ch) < 0x100 else f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return "".join(out)


class BakeError(Exception):
    """Base class of the errors bakecli reports as one line."""

    exit_code = EXIT_BAKE_FAILED


class InputError(BakeError, ValueError):
    """Bad input: a file, mesh or option the user must fix (exit code 2).

    `path` (the file the message is about) leads the message as `shown` writes it: a
    newline or an undecodable byte in a file name does not split or garble the line."""

    exit_code = EXIT_INPUT_ERROR

    def __init__(self, message: str, path: str | os.PathLike | None = None) -> None:
        self.path = (None if path is None else
                     os.fspath(path) if isinstance(path, os.PathLike) else str(path))
        super().__init__(f"{shown(self.path)}: {message}" if self.path else message)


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
