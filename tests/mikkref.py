"""mikkref.py: the reference mikktspace.c, compiled at test time and called through ctypes.

`reference_tangents(positions, normals, uvs)` returns what ``genTangSpaceDefault`` writes
for a triangle list given per corner, (F, 3, 3) float32 tangents and (F, 3) float32 signs,
the same layout as `bakecli.tangents.corner_tangents`. The C sources are in
tests/mikktspace_ref/ (see the README there); the shared library is built once per
source version into ``$XDG_CACHE_HOME/bakecli-tests`` (default ~/.cache), or a temp
folder when that is not writable. No C compiler: `pytest.fail`, not a skip.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

SOURCES = Path(__file__).resolve().parent / "mikktspace_ref"
_FILES = ("mikktspace.c", "mikktspace.h", "bakecli_mikk.c")
#: -ffp-contract=off: no fused multiply-adds, so float32 results match x86-64's default
#: code on every architecture (aarch64 compilers fuse by default).
_CFLAGS = ("-O2", "-ffp-contract=off", "-fPIC", "-shared", "-std=c99")


def _cache_folder() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "bakecli-tests"
    try:
        base.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=base, delete=True)
        probe.close()
        return base
    except OSError:
        return Path(tempfile.mkdtemp(prefix="bakecli-mikk-"))


@functools.cache
def library() -> ctypes.CDLL:
    """The compiled reference (built on first use)."""
    digest = hashlib.sha256()
    for name in _FILES:
        digest.update((SOURCES / name).read_bytes())
    digest.update(" ".join(_CFLAGS).encode())
    target = _cache_folder() / f"mikktspace-{digest.hexdigest()[:16]}.so"
    if not target.exists():
        compiler = os.environ.get("CC") or next(
            (c for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
        if compiler is None:
            pytest.fail("no C compiler (cc, gcc or clang) to build the reference "
                        "mikktspace.c; install one (CI machines have gcc)")
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        cmd = [compiler, *_CFLAGS, "-o", str(tmp), str(SOURCES / "mikktspace.c"),
               str(SOURCES / "bakecli_mikk.c"), "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            pytest.fail(f"building the reference mikktspace.c failed: {' '.join(cmd)}\n"
                        f"{done.stderr}")
        os.replace(tmp, target)
    lib = ctypes.CDLL(str(target))
    fptr = ctypes.POINTER(ctypes.c_float)
    lib.bakecli_mikk_tangents.argtypes = [ctypes.c_int, fptr, fptr, fptr, fptr, fptr]
    lib.bakecli_mikk_tangents.restype = ctypes.c_int
    return lib


def reference_tangents(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """genTangSpaceDefault on per-corner arrays (F, 3, 3), (F, 3, 3), (F, 3, 2):
    ((F, 3, 3) float32 tangents, (F, 3) float32 signs)."""
    pos = np.ascontiguousarray(positions, np.float32)
    nrm = np.ascontiguousarray(normals, np.float32)
    uv = np.ascontiguousarray(uvs, np.float32)
    faces = pos.shape[0]
    tangent = np.zeros((faces, 3, 3), np.float32)
    sign = np.zeros((faces, 3), np.float32)
    fptr = ctypes.POINTER(ctypes.c_float)
    ok = library().bakecli_mikk_tangents(
        faces, pos.ctypes.data_as(fptr), nrm.ctypes.data_as(fptr), uv.ctypes.data_as(fptr),
        tangent.ctypes.data_as(fptr), sign.ctypes.data_as(fptr))
    if not ok:
        raise RuntimeError("genTangSpaceDefault failed")
    return tangent, sign
