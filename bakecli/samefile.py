"""samefile.py: whether an output would be the same file as an input.

Paths are compared resolved (symlinks, ``..`` and the working folder taken out: ``sub/../out``
and a symlink to ``out`` are ``out``) and, where both files exist, by device and inode
(hard links, bind mounts), so that no spelling of a path lets a write destroy an input.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from .errors import InputError


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when paths `a` and `b` name one file: equal resolved paths, or (both
    existing) the same device and inode."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def file_key(path: str | os.PathLike) -> tuple:
    """A key equal for every spelling of one file or folder: (device, inode) when it
    exists, else its resolved path."""
    try:
        st = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(path))
    return ("inode", st.st_dev, st.st_ino)


def refuse_overwrite(outputs: Iterable[str | os.PathLike],
                     inputs: Iterable[str | os.PathLike | None],
                     what: str = "input") -> None:
    """Raise `InputError` naming the first output that is the same file as an input
    (`what` says which kind of input, for the message)."""
    sources = [p for p in inputs if p]
    for out in outputs:
        for src in sources:
            if same_file(out, src):
                raise InputError(f"output would overwrite the {what} {src}", Path(out))
