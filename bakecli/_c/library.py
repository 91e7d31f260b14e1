"""library.py: bakecli's compiled C library (this folder), loaded with ctypes.

The library that ``pip install`` built beside these sources when its key (a hash of the
sources and flags, `build.source_key`) is current; else one compiled now into the cache
folder (a source tree on PYTHONPATH, or C sources edited since the install). It holds
MikkTSpace (`bakecli.tangents`), the OBJ reader's fast path (`bakecli.mesh.meshread`) and
the corner welding of the scene formats (`bakecli.mesh.polygons`);
a second library holds ufbx (`bakecli.mesh.fbx`), compiled apart because it takes
~15 s.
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
    """The compiled library of MikkTSpace and the OBJ scanner, built from the current
    sources (its key)."""
    return _load("mikktspace", open_library, "bakecli_mikk_key")


@functools.cache
def fbx_library() -> ctypes.CDLL:
    """The compiled ufbx library (`bakecli.mesh.fbx`), built from the current sources."""
    return _load("fbx", open_fbx_library, "bakecli_fbx_key")


def _load(name: str, opener, key_function: str) -> ctypes.CDLL:
    """Library `name` (build.LIBRARIES) of the current key: installed, or compiled into
    the cache folder (its file ``NAME-KEY.so``) on first use."""
    from .. import _numba

    key = build.source_key(name)
    for path in build.installed_libraries(name):
        lib = opener(path)
        if getattr(lib, key_function)() == key.encode():
            return lib
    file_name = f"{name}-{key}{build.LIBRARY_SUFFIX}"
    for folder in (_numba.cache_root(), _numba._fallback_dir().parent):
        path = folder / file_name
        if not path.is_file():
            try:
                build.compile_library(path, name)
            except OSError:  # not writable (a read-only home): the temp folder's
                continue
        with contextlib.suppress(OSError):
            os.utime(path)  # "last used", for `_numba._sweep_stale`
        return opener(path)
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
    if hasattr(lib, "bakecli_mikk_fast"):  # an older build (another key) has none
        lib.bakecli_mikk_fast.argtypes = [ctypes.c_int, fptr, fptr, fptr, fptr, fptr,
                                          ctypes.c_int, ctypes.c_int]
        lib.bakecli_mikk_fast.restype = ctypes.c_int
    if hasattr(lib, "bakecli_weld"):  # an older build (another key) has none
        lib.bakecli_weld.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64,
                                     ctypes.c_void_p, ctypes.c_void_p]
        lib.bakecli_weld.restype = ctypes.c_int64
    if hasattr(lib, "bakecli_obj_scan"):
        lib.bakecli_obj_scan.argtypes = [ctypes.c_char_p, ctypes.c_int64,
                                         ctypes.POINTER(ObjCounts),
                                         ctypes.POINTER(ObjArrays), ctypes.c_int]
        lib.bakecli_obj_scan.restype = ctypes.c_int
    return lib


class FbxScene(ctypes.Structure):
    """bakecli_fbx.c's FbxScene: what a scene holds beside its meshes, and its units."""

    _fields_ = [*((name, ctypes.c_int64) for name in (
        "meshes", "animated_stacks", "skins", "blend_shapes", "nurbs", "file_up_axis")),
        ("file_unit_meters", ctypes.c_double)]


class FbxMesh(ctypes.Structure):
    """bakecli_fbx.c's FbxMesh: one mesh node's counts and geometry-to-world matrix."""

    _fields_ = [*((name, ctypes.c_int64) for name in (
        "points", "corners", "faces", "has_normals", "uv_sets", "color_sets", "materials",
        "point_faces", "line_faces")), ("a", ctypes.c_double * 12)]


def open_fbx_library(path: Path) -> ctypes.CDLL:
    """Load the ufbx library at `path` and declare its functions (bakecli_fbx.c)."""
    lib = ctypes.CDLL(str(path))
    vp, i64, dptr = ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p
    lib.bakecli_fbx_key.argtypes = []
    lib.bakecli_fbx_key.restype = ctypes.c_char_p
    lib.bakecli_fbx_load.argtypes = [ctypes.c_char_p, i64, ctypes.c_char_p, i64]
    lib.bakecli_fbx_load.restype = vp
    lib.bakecli_fbx_free.argtypes = [vp]
    lib.bakecli_fbx_free.restype = None
    lib.bakecli_fbx_scene.argtypes = [vp, ctypes.POINTER(FbxScene)]
    lib.bakecli_fbx_scene.restype = None
    lib.bakecli_fbx_info.argtypes = [vp, i64, ctypes.POINTER(FbxMesh)]
    lib.bakecli_fbx_info.restype = ctypes.c_int
    lib.bakecli_fbx_name.argtypes = [vp, i64, ctypes.c_int, i64]
    lib.bakecli_fbx_name.restype = ctypes.c_char_p
    lib.bakecli_fbx_texture_content.argtypes = [vp, i64, i64, ctypes.c_int,
                                                ctypes.POINTER(i64)]
    lib.bakecli_fbx_texture_content.restype = vp
    lib.bakecli_fbx_fill.argtypes = [vp, i64, i64, *([dptr] * 8)]
    lib.bakecli_fbx_fill.restype = ctypes.c_int
    return lib
