"""library.py: bakecli's compiled C library (this folder), loaded with ctypes.

The library that ``pip install`` built beside these sources when its key (a hash of the
sources and flags, `build.source_key`) is current; else one compiled now into the cache
folder (a source tree on PYTHONPATH, or C sources edited since the install). It holds
MikkTSpace (`bakecli.tangents`) and the OBJ reader's fast path (`bakecli.mesh.meshread`).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import os
from pathlib import Path

from . import build


@functools.cache
def library() -> ctypes.CDLL:
    """The compiled library, built from the current sources (its key)."""
    from .. import _numba

    key = build.source_key()
    for path in build.installed_libraries():
        lib = open_library(path)
        if lib.bakecli_mikk_key() == key.encode():
            return lib
    name = f"mikktspace-{key}{build.LIBRARY_SUFFIX}"
    for folder in (_numba.cache_root(), _numba._fallback_dir().parent):
        path = folder / name
        if not path.is_file():
            try:
                build.compile_library(path)
            except OSError:  # not writable (a read-only home): the temp folder's
                continue
        with contextlib.suppress(OSError):
            os.utime(path)  # "last used", for `_numba._sweep_stale`
        return open_library(path)
    raise RuntimeError(f"no writable folder to build bakecli's C library in "
                       f"({_numba.cache_root()}, {_numba._fallback_dir().parent})")


class ObjCounts(ctypes.Structure):
    """bakecli_obj.c's ObjCounts: what a scan of an OBJ found."""

    _fields_ = [(name, ctypes.c_int64) for name in (
        "n_v", "w_v", "n_vt", "w_vt", "n_vn", "n_f", "n_numbers", "n_struct",
        "final_newline", "last_is_element", "line")]


class ObjArrays(ctypes.Structure):
    """bakecli_obj.c's ObjArrays: where the second pass writes (numpy arrays' data)."""

    _fields_ = [(name, ctypes.c_void_p) for name in (
        "v", "vt", "vn", "face_corners", "face_form", "numbers", "struct_kind",
        "struct_faces", "struct_start", "struct_end")]


def open_library(path: Path) -> ctypes.CDLL:
    """Load the library at `path` and declare its functions (bakecli_mikk.c,
    bakecli_obj.c)."""
    lib = ctypes.CDLL(str(path))
    lib.bakecli_mikk_key.argtypes = []
    lib.bakecli_mikk_key.restype = ctypes.c_char_p
    fptr = ctypes.POINTER(ctypes.c_float)
    lib.bakecli_mikk_tangents.argtypes = [ctypes.c_int, fptr, fptr, fptr, fptr, fptr,
                                          ctypes.c_int]
    lib.bakecli_mikk_tangents.restype = ctypes.c_int
    if hasattr(lib, "bakecli_obj_scan"):  # an older build (another key) has none
        lib.bakecli_obj_scan.argtypes = [ctypes.c_char_p, ctypes.c_int64,
                                         ctypes.POINTER(ObjCounts),
                                         ctypes.POINTER(ObjArrays), ctypes.c_int]
        lib.bakecli_obj_scan.restype = ctypes.c_int
    return lib
