"""_numba.py: numba's njit, imported on first use so `bakecli --help` stays instant.

Kernels are compiled with ``cache=True`` (compiled once per machine) and ``nogil=True``
so tiles run in parallel threads.

The compiled cache lives in a folder named for the state of bakecli's sources
(`cache_dir`). numba checks a cached kernel only against its own source file, but
kernels inline device functions from other modules (barycentric.lerp3 into the shading
kernel, say): after an edit to one of those, numba's own cache would keep running the
old code. A new folder per source state rules that out. NUMBA_CACHE_DIR, when set,
wins.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

_PACKAGE = Path(__file__).resolve().parent
_configured = False


def cache_dir() -> Path:
    """Where bakecli's compiled kernels are cached: ``bakecli/__pycache__/numba-<key>``
    (or ``$XDG_CACHE_HOME/bakecli/numba-<key>`` when the package folder is read-only),
    the key a hash of the names, sizes and mtimes of bakecli's source files."""
    digest = hashlib.sha1()
    for path in sorted(_PACKAGE.rglob("*.py")):
        st = path.stat()
        digest.update(f"{path.relative_to(_PACKAGE)}:{st.st_size}:{st.st_mtime_ns};".encode())
    root = _PACKAGE / "__pycache__"
    if not os.access(_PACKAGE, os.W_OK) or (root.exists() and not os.access(root, os.W_OK)):
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
        root = Path(base) / "bakecli"
    return root / f"numba-{digest.hexdigest()[:16]}"


def numba_module() -> Any:
    """numba, imported with bakecli's kernel cache folder set (once per process); the
    folders of earlier source states are removed."""
    global _configured
    import numba

    if not _configured:
        _configured = True
        if not os.environ.get("NUMBA_CACHE_DIR"):
            from numba.core import config

            folder = cache_dir()
            config.CACHE_DIR = str(folder)
            if not folder.exists():
                for old in folder.parent.glob("numba-*"):
                    if old.name != folder.name:  # another process may be filling it
                        shutil.rmtree(old, ignore_errors=True)
    return numba


def njit(*args: Any, **kwargs: Any) -> Callable:
    """numba.njit, deferred: the decorated function compiles on its first call."""

    def wrap(fn: Callable) -> Callable:
        compiled: list[Callable] = []

        def call(*a: Any) -> Any:
            if not compiled:
                compiled.append(numba_module().njit(*args, **kwargs)(fn))
            return compiled[0](*a)

        call.__name__ = fn.__name__
        call.__doc__ = fn.__doc__
        call.py_func = fn  # type: ignore[attr-defined]
        return call

    return wrap


def device(fn: Callable) -> Callable:
    """numba.njit(inline="always") now: a small helper that compiled kernels call.

    Kernels resolve the functions they call when they compile, so a helper must already
    be a numba dispatcher; importing a module that defines one imports numba (the CLI
    imports such modules only inside commands, so `--help` stays fast).
    """
    return numba_module().njit(cache=True, nogil=True, inline="always")(fn)


def subroutine(fn: Callable) -> Callable:
    """numba.njit now, not inlined: a helper that compiled kernels call (like `device`),
    for a block of work a kernel runs from inside a branch; inlined there, numba would
    reference-count every array the helper touches on each call."""
    return numba_module().njit(cache=True, nogil=True)(fn)
