"""_numba.py: numba's njit, imported on first use so `bakecli --help` stays instant.

Kernels are compiled with ``cache=True`` (compiled once per machine into __pycache__)
and ``nogil=True`` so tiles run in parallel threads.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def njit(*args: Any, **kwargs: Any) -> Callable:
    """numba.njit, deferred: the decorated function compiles on its first call."""

    def wrap(fn: Callable) -> Callable:
        compiled: list[Callable] = []

        def call(*a: Any) -> Any:
            if not compiled:
                import numba

                compiled.append(numba.njit(*args, **kwargs)(fn))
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
    import numba

    return numba.njit(cache=True, nogil=True, inline="always")(fn)


def subroutine(fn: Callable) -> Callable:
    """numba.njit now, not inlined: a helper that compiled kernels call (like `device`),
    for a block of work a kernel runs from inside a branch; inlined there, numba would
    reference-count every array the helper touches on each call."""
    import numba

    return numba.njit(cache=True, nogil=True)(fn)
