"""build.py: how bakecli's C libraries (this folder) are compiled.

Two libraries: "mikktspace" (MikkTSpace and the OBJ scanner, loaded on every bake) and
"fbx" (ufbx and its front end, ~15 s to compile, loaded only to read an FBX file).
Used by setup.py at ``pip install`` (setuptools extensions, ``bakecli/_c/_mikktspace``
and ``bakecli/_c/_fbx`` plus the interpreter's extension suffix) and by
`bakecli._c.library` at run time when no usable build is installed (a source tree run
through PYTHONPATH, or C sources edited after ``pip install -e``): then the library is
compiled once into the user's cache folder. Standard library only, so setup.py can
load this file before bakecli's dependencies are installed.

The flags keep float32 results the reference's on every architecture: -O2 without
fast-math (no reassociation), and -ffp-contract=off (no fused multiply-adds, which
aarch64 compilers and x86-64 with FMA targets emit by default). Each build embeds
`source_key` (``bakecli_mikk_key()``, ``bakecli_fbx_key()``), so a library built from
other sources or flags is recognised and not used.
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
#: Each library's sources (compiled in this order), headers (inputs of its key too),
#: file stem and the macro that carries its key into `source_key`'s function.
LIBRARIES = {
    "mikktspace": (("mikktspace.c", "bakecli_mikk.c", "bakecli_mikkfast.c", "bakecli_obj.c",
                    "bakecli_weld.c"),
                   ("mikktspace.h",), "_mikktspace", "BAKECLI_MIKK_KEY"),
    "fbx": (("ufbx/ufbx.c", "bakecli_fbx.c"), ("ufbx/ufbx.h",), "_fbx", "BAKECLI_FBX_KEY"),
}
#: Macros each library is compiled with (inputs of its key): ufbx keeps the stack of
#: checks that failed, which words a corrupt file's error.
DEFINES = {"mikktspace": (), "fbx": ("UFBX_ENABLE_ERROR_STACK",)}
SOURCES, HEADERS = LIBRARIES["mikktspace"][:2]
#: The extension's module name: the library is a plain C library loaded with ctypes,
#: built as a setuptools extension only to be compiled and installed by ``pip install``.
EXTENSION = "bakecli._c._mikktspace"
CFLAGS = ("-O2", "-ffp-contract=off", "-fno-fast-math", "-std=c99")
#: MSVC's equivalents (no contraction under /fp:precise unless /fp:contract).
MSVC_FLAGS = ("/O2", "/fp:precise")
#: The file suffix of a shared library built at run time (`compile_library`).
LIBRARY_SUFFIX = ".dylib" if sys.platform == "darwin" else ".so"


def source_key(library: str = "mikktspace") -> str:
    """16 hex digits: a hash of a library's C sources' names and contents and of the
    flags."""
    sources, headers = LIBRARIES[library][:2]
    digest = hashlib.sha256()
    for name in (*sources, *headers):
        digest.update(f"{name}:".encode())
        digest.update(hashlib.sha256((HERE / name).read_bytes()).digest())
    digest.update(" ".join(CFLAGS + MSVC_FLAGS + DEFINES[library]).encode())
    return digest.hexdigest()[:16]


def extension_kwargs(library: str = "mikktspace") -> dict:
    """setuptools.Extension's keyword arguments for a library (setup.py)."""
    sources, headers, stem, macro = LIBRARIES[library]
    msvc = sys.platform == "win32"
    return {
        "name": f"bakecli._c.{stem}",
        "sources": [f"bakecli/_c/{name}" for name in sources],
        "depends": [f"bakecli/_c/{name}" for name in headers],
        "define_macros": [(macro, f'"{source_key(library)}"'),
                          *((name, None) for name in DEFINES[library])],
        "extra_compile_args": list(MSVC_FLAGS if msvc else CFLAGS),
        "libraries": [] if msvc else ["m", "pthread"],
    }


def installed_libraries(library: str = "mikktspace") -> list[Path]:
    """A library as ``pip install`` builds it beside these sources (any extension
    suffix of this interpreter), where present."""
    stem = LIBRARIES[library][2]
    return [HERE / f"{stem}{suffix}" for suffix in importlib.machinery.EXTENSION_SUFFIXES
            if (HERE / f"{stem}{suffix}").is_file()]


def compile_library(target: Path, library: str = "mikktspace") -> None:
    """Compile a library into `target` (a shared library) with the system C compiler
    ($CC, else cc, gcc or clang), atomically (a temp file, then a rename).

    Raises RuntimeError naming the problem when there is no compiler or it fails, and
    OSError (PermissionError) when the target's folder cannot be written.
    """
    sources, _, _, macro = LIBRARIES[library]
    compiler = os.environ.get("CC") or next(
        (c for c in ("cc", "gcc", "clang") if shutil.which(c)), None)
    if compiler is None:
        raise RuntimeError(
            f"bakecli's {library} library is not built and there is no C compiler (cc, gcc "
            "or clang) to build it: install bakecli with pip on a machine with one")
    target.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(target.parent, os.W_OK):
        raise PermissionError(f"{target.parent} is not writable")
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    cmd = [compiler, *CFLAGS, "-fPIC", "-shared", f'-D{macro}="{source_key(library)}"',
           *(f"-D{name}" for name in DEFINES[library]), "-o", str(tmp),
           *(str(HERE / name) for name in sources), "-lm", "-lpthread"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"building bakecli's {library} library failed: {' '.join(cmd)}\n"
                           f"{done.stderr.strip()}")
    os.replace(tmp, target)
