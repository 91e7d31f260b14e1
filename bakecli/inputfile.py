"""inputfile.py: the checks every input file passes before a reader opens it.

A FIFO, a socket or a device given as an image, a config or a manifest made a reader
block forever (a FIFO: open(2) waits for a writer, and no signal handler runs inside it)
or read without end (/dev/zero: ~23 GB until the kernel killed it). So the file is
opened without blocking, and must be a regular file no larger than the cap of its kind.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import InputError

#: Size caps, bytes. A TOML config or manifest is text a person writes; an image
#: holds at most a 16384 x 16384 map of 4 float32 channels (4 GiB) plus headers.
MAX_TOML_BYTES = 16 * 2**20
MAX_IMAGE_BYTES = 5 * 2**30


def check_regular_file(path: str | os.PathLike, what: str, max_bytes: int) -> int:
    """Refuse `path` unless it is a regular file of at most `max_bytes`; return its size.

    Opened with O_NONBLOCK (a FIFO opens at once instead of waiting for a writer) and
    judged by fstat of that open file, so what is checked is what a reader would get.
    Raises `InputError` naming the file; `what` ("image", "config file") words it.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except FileNotFoundError:
        raise InputError(f"{what} does not exist", p) from None
    except IsADirectoryError:
        raise InputError(f"is a directory, not a {what}", p) from None
    except OSError as exc:
        raise InputError(f"cannot read {what} ({exc.strerror or exc})", p) from None
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"is a directory, not a {what}", p)
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device"
                if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "a socket"
                if stat.S_ISSOCK(st.st_mode) else "not a file")
        raise InputError(f"{what} is not a regular file ({kind}); reading it could block "
                         "or never end", p)
    if st.st_size > max_bytes:
        raise InputError(f"{what} is {st.st_size / 2**20:,.0f} MiB, over the "
                         f"{max_bytes / 2**20:,.0f} MiB a {what} may be", p)
    return st.st_size
