"""fsnames.py: file names as POSIX holds them (bytes), opened by the C++ libraries.

A POSIX file name is any bytes but NUL and "/": Python gives a name that is not UTF-8 as
a str with surrogate escapes (b"low_\\xff.obj" -> "low_\\udcff.obj"), which Python's own
file functions take back, but which OpenImageIO's Python API (pybind11: UTF-8 text
only) refuses with a TypeError. And a name may hold a newline, a tab or an escape
sequence, which would split or garble a one-line message.

A name is printed through `errors.shown` (the control characters, line separators and
undecodable bytes escaped); `library_path` is a name for the same file that encodes as
UTF-8, for the C++ libraries: through ``/proc/self/fd`` of the opened folder or file
when the name itself does not encode.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from .errors import InputError

#: Where Linux lists this process's open files by number: a UTF-8 name for any of them.
PROC_FD = "/proc/self/fd"


def encodes(path: str | os.PathLike) -> bool:
    """Whether `path` is UTF-8 text as it stands (no surrogate escapes), so a library
    taking UTF-8 text can open it by this name."""
    try:
        os.fspath(path).encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


@contextlib.contextmanager
def library_path(path: str | os.PathLike, *, create: bool = False) -> Iterator[str]:
    """A name of `path` that encodes as UTF-8, valid inside the block: `path` itself
    when it does; else ``/proc/self/fd/N/NAME`` with N the opened folder, when only the
    folder's name does not encode (and always with `create`: the file to be made must
    have a name that encodes); else ``/proc/self/fd/N`` with N the opened file (a
    reader then finds the format from the contents, not the extension).
    Raises `InputError` naming the file without ``/proc`` (or when `create` and the
    file's own name does not encode), and OSError when the folder or file cannot be
    opened."""
    text = os.fspath(path)
    if encodes(text):
        yield text
        return
    if not os.path.isdir(PROC_FD):
        raise InputError("the file name is not UTF-8, which OpenImageIO needs, and this "
                         "system has no /proc/self/fd to reach it by another; rename it",
                         text)
    p = Path(text)
    folder, name = (str(p.parent) or "."), p.name
    if encodes(name):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        alias = f"{PROC_FD}/{fd}/{name}"
    elif create:
        raise InputError("the file name is not UTF-8, which OpenImageIO needs; rename it",
                         text)
    else:
        fd = os.open(text, os.O_RDONLY)
        alias = f"{PROC_FD}/{fd}"
    try:
        yield alias
    finally:
        os.close(fd)
