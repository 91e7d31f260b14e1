"""build.py: how bakecli's C library (MikkTSpace, this folder) is compiled.

Used by setup.py at ``pip install`` (a setuptools extension, ``bakecli/_c/_mikktspace``
plus the interpreter's extension suffix) and by `bakecli.tangents` at run time when no
usable build is installed (a source tree run through PYTHONPATH, or C sources edited
after ``pip install -e``): then the library is compiled once into the user's cache
folder. Standard library only, so setup.py can load this file before bakecli's
dependencies are installed.

The flags keep float32 results the reference's on every architecture: -O2 without
fast-math (no reassociation), and -ffp-contract=off (no fused multiply-adds, which
aarch64 compilers and x86-64 with FMA targets emit by default). Each build embeds
`source_key` (``bakecli_mikk_key()``), so a library built from other sources or flags is
recognised and not used.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: Compiled, in this order; mikktspace.h is the third input of the key.
SOURCES = ("mikktspace.c", "bakecli_mikk.c", "bakecli_obj.c")
HEADERS = ("mikktspace.h",)
#: The extension's module name: the library is a plain C library loaded with ctypes,
#: built as a setuptools extension only to be compiled and installed by ``pip install``.
EXTENSION = "bakecli._c._mikktspace"
CFLAGS = ("-O2", "-ffp-contract=off", "-fno-fast-math", "-std=c99")
#: MSVC's equivalents (no contraction under /fp:precise unless /fp:contract).
MSVC_FLAGS = ("/O2", "/fp:precise")
#: The file suffix of a shared library built at run time (`compile_library`).
LIBRARY_SUFFIX = ".dylib" if sys.platform == "darwin" else ".so"


def source_key() -> str:
    """16 hex digits: a hash of the C sources' names and contents and of the flags."""
    digest = hashlib.sha256()
    for name in (*SOURCES, *HEADERS):
        digest.update(f"{name}:".encode())
        digest.update(hashlib.sha256((HERE / name).read_bytes()).digest())
    digest.update(" ".join(CFLAGS + MSVC_FLAGS).encode())
    return digest.hexdigest()[:16]


def extension_kwargs() -> dict:
    """setuptools.Extension's keyword arguments for the library (setup.py)."""
    msvc = sys.platform == "win32"
    return {
        "name": EXTENSION,
        "sources": [f"bakecli/_c/{name}" for name in SOURCES],
        "depends": [f"bakecli/_c/{name}" for name in HEADERS],
        "define_macros": [("BAKECLI_MIKK_KEY", f'"{source_key()}"')],
        "extra_compile_args": list(MSVC_FLAGS if msvc else CFLAGS),
        "libraries": [] if msvc else ["m"],
    }


def installed_libraries() -> list[Path]:
    """The library as ``pip install`` builds it beside these sources (any extension
    suffix of this interpreter), where present."""
    return [HERE / f"_mikktspace{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES
            if (HERE / f"_mikktspace{suffix}").is_file()]


def compile_library(target: Path) -> None:
    """Compile the library into `target` (a shared library) with the system C compiler
    ($CC, else cc, gcc or clang), atomically (a temp file, then a rename).

    Raises RuntimeError naming the problem when there is no compiler or it fails, and
    OSError (PermissionError) when the target's folder cannot be written.
    """
    compiler = os.environ.get("CC") or next(
        (c for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
    if compiler is None:
        raise RuntimeError(
            "bakecli's MikkTSpace library is not built and there is no C compiler (cc, gcc "
            "or clang) to build it: install bakecli with pip on a machine with one")
    target.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(target.parent, os.W_OK):
        raise PermissionError(f"{target.parent} is not writable")
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    cmd = [compiler, *CFLAGS, "-fPIC", "-shared", f'-DBAKECLI_MIKK_KEY="{source_key()}"',
           "-o", str(tmp), *(str(HERE / name) for name in SOURCES), "-lm"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"building bakecli's MikkTSpace library failed: {' '.join(cmd)}\n"
                           f"{done.stderr.strip()}")
    os.replace(tmp, target)
