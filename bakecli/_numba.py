"""_numba.py: numba's njit, imported on first use so `bakecli --help` stays instant.

Kernels are compiled with ``cache=True`` (compiled once per source state, below). The
ones that run per tile or per band (rasterize, raygen, embree, shading, tilepass,
padding, ...) also with ``nogil=True``, so tiles run in parallel threads; the MikkTSpace
kernels of tangents.py run once per bake, before the tiles, and hold the GIL.

The compiled cache lives in one folder per *content* of bakecli's sources and the
numba / llvmlite / Python versions (`cache_dir`), under the user's cache folder, so any
clone, CI checkout or non-editable install of the same code reuses it, whatever its path
and file times. Two reasons for a folder per source state: numba checks a cached kernel
only against its own source file, but kernels inline device functions from other
modules (barycentric.lerp3 into the shading kernel, say), so after an edit to one of
those numba's own check would keep running the old code; and numba files a kernel under
a hash of its file's absolute folder, which differs per clone. bakecli's kernels are
therefore located by `_PackageLocator` (the folder below, keyed by content, not by path).

Where: ``$BAKECLI_CACHE_DIR``, else ``$NUMBA_CACHE_DIR``, else
``$XDG_CACHE_HOME/bakecli`` (default ``~/.cache/bakecli``); inside it ``numba-<key>``.
`bakecli warmup` compiles every kernel into it (for CI images).
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

_PACKAGE = Path(__file__).resolve().parent
#: Folders of other source states unused for this long are removed (seconds).
STALE_AFTER_S = 7 * 24 * 3600
_configured = False


def cache_root() -> Path:
    """The folder holding one ``numba-<key>`` folder per source state (see module doc)."""
    for var in ("BAKECLI_CACHE_DIR", "NUMBA_CACHE_DIR"):
        if os.environ.get(var):
            return Path(os.environ[var])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
    return Path(base) / "bakecli"


@functools.cache
def source_key() -> str:
    """16 hex digits: a hash of the relative paths and contents of bakecli's source
    files, and of the numba, llvmlite and Python versions (not of paths or mtimes)."""
    import llvmlite
    import numba

    digest = hashlib.sha256()
    digest.update(f"numba={numba.__version__};llvmlite={llvmlite.__version__};".encode())
    digest.update(f"python={sys.version_info[:3]}{getattr(sys, 'abiflags', '')};".encode())
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(f"{path.relative_to(_PACKAGE).as_posix()}:".encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """Where bakecli's compiled kernels are cached: ``cache_root() / numba-<source_key>``."""
    return cache_root() / f"numba-{source_key()}"


def _fallback_dir() -> Path:
    """Where kernels are cached when `cache_dir` cannot be written (e.g. a read-only
    home in a container): a per-user folder in the system's temp folder, same key."""
    import tempfile

    return Path(tempfile.gettempdir()) / f"bakecli-{os.getuid()}" / f"numba-{source_key()}"


#: Set by the CLI (`skip_blas_probe`): this process runs bakecli's kernels only.
_no_blas_probe = False


def skip_blas_probe() -> None:
    """Tell numba, before it first loads a kernel in this process, that there is no BLAS.

    Whenever numba's CPU target loads a kernel (from the cache too) it imports
    ``numba.np.arraymath``, which probes for BLAS by importing ``scipy.linalg``: 0.3-0.45 s
    of a small bake's 1.5 s warm process (``-X importtime``, 2 cores). bakecli's kernels
    call no BLAS (no ``np.dot``, no ``np.linalg`` inside a kernel; one that did would fail
    to compile in the tests), so the probe buys nothing. Only the CLI calls this: a
    program that imports bakecli as a library may use numba's linear algebra itself.
    """
    global _no_blas_probe
    _no_blas_probe = True
    if _configured:
        _skip_blas_probe()


def _skip_blas_probe() -> None:
    if "numba.np.arraymath" in sys.modules:
        return  # probed already
    try:
        import numba.np.linalg as linalg
    except ImportError:
        return

    def no_blas() -> None:
        raise ImportError("bakecli's kernels use no BLAS")

    linalg.ensure_blas = no_blas


def numba_module() -> Any:
    """numba, with bakecli's kernels located in `cache_dir` (set up once per process);
    folders of other source states left unused for `STALE_AFTER_S` are removed."""
    global _configured
    import numba

    if not _configured:
        _configured = True
        if _no_blas_probe:
            _skip_blas_probe()
        _install_locator()
        folder = cache_dir()
        if folder.exists():
            with _suppress_os_error():
                os.utime(folder)  # "last used", for the sweep of other processes
        else:
            _sweep_stale(folder)
    return numba


def _sweep_stale(keep: Path) -> None:
    """Remove ``numba-*`` folders beside `keep` that nobody used for `STALE_AFTER_S`
    (recent ones may belong to another clone or a process filling them), and the
    ``mikktspace-*`` libraries that `tangents` built there at run time, likewise."""
    if not keep.parent.is_dir():
        return
    now = time.time()
    for old in keep.parent.glob("numba-*"):
        with _suppress_os_error():
            if old.name != keep.name and now - old.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(old, ignore_errors=True)
    for old in keep.parent.glob("mikktspace-*"):
        with _suppress_os_error():
            if now - old.stat().st_mtime > STALE_AFTER_S:
                old.unlink()


def _suppress_os_error() -> Any:
    import contextlib

    return contextlib.suppress(OSError)


def _install_locator() -> None:
    """Put `_PackageLocator` first in numba's list of cache locators (it answers only
    for bakecli's own source files; any other function is located as numba does)."""
    from numba.core import caching

    class _PackageLocator(caching._CacheLocator):
        """A bakecli kernel's cache: `cache_dir()` / the module's subfolder in the
        package; fresh while the package's `source_key` is the same."""

        def __init__(self, py_func: Callable, py_file: str, root: Path) -> None:
            self._py_file = py_file  # numba's warnings name it
            self._lineno = py_func.__code__.co_firstlineno
            rel = Path(py_file).resolve().relative_to(_PACKAGE).parent
            self._cache_path = str(root / rel)

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            return source_key()

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Callable, py_file: str) -> Any:
            try:
                Path(py_file).resolve().relative_to(_PACKAGE)
            except (ValueError, OSError):
                return None
            for root in (cache_dir(), _fallback_dir()):
                self = cls(py_func, py_file, root)
                try:
                    self.ensure_cache_path()
                except OSError:  # not writable (a read-only home): the next one
                    continue
                return self
            return None  # numba's own locators take over

    impl = caching.CacheImpl
    impl._locator_classes = [_PackageLocator] + [
        c for c in impl._locator_classes if c.__name__ != "_PackageLocator"]


def njit(*args: Any, **kwargs: Any) -> Callable:
    """numba.njit, deferred: the decorated function compiles on its first call."""

    def wrap(fn: Callable) -> Callable:
        compiled: list[Callable] = []

        def dispatcher() -> Any:
            if not compiled:
                compiled.append(numba_module().njit(*args, **kwargs)(fn))
            return compiled[0]

        def call(*a: Any) -> Any:
            return dispatcher()(*a)

        call.__name__ = fn.__name__
        call.__doc__ = fn.__doc__
        call.py_func = fn  # type: ignore[attr-defined]
        call.dispatcher = dispatcher  # type: ignore[attr-defined]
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
