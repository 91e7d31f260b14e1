"""unwrap.py: give a low-poly UVs with xatlas, in a separate process.

xatlas 0.0.11 can crash (segfault) on some large closed meshes, and a crash must not take
the baker down with it: the unwrap runs in a child Python process, and a crash or a
time-out becomes a one-line error. Output vertices are re-indexed by xatlas: vertex i of
the result is input vertex ``vmap[i]`` with a new UV (seams are split vertices).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from .errors import BakeFailed
from .mesh.meshio import MeshArrays

#: Seconds an unwrap may take before it is given up (xatlas takes ~7 s at 20k triangles).
UNWRAP_TIMEOUT = 600


def unwrap(mesh: MeshArrays, *, resolution: int = 1024, padding: int = 4) -> MeshArrays:
    """A copy of `mesh` with new xatlas UVs in [0, 1] (v up), vertices split at seams.

    `resolution` and `padding` (texels) set the atlas packing so that islands keep at
    least `padding` texels between them at that map size.
    """
    _sweep_orphaned_folders()
    with tempfile.TemporaryDirectory(prefix=f"{_FOLDER_PREFIX}{os.getpid()}-") as tmp:
        src = Path(tmp) / "in.npz"
        dst = Path(tmp) / "out.npz"
        try:
            np.savez(src, positions=mesh.positions, faces=mesh.faces,
                     resolution=resolution, padding=padding)
        except OSError as exc:  # a full /tmp, a file size limit: name where, not just why
            raise BakeFailed(f"{src}: cannot write the unwrap's input "
                             f"({exc.strerror or exc}); give the low-poly UVs") from None
        cmd = [sys.executable, "-m", "bakecli.unwrap", str(src), str(dst)]
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            [str(Path(__file__).resolve().parents[1])] + [env.get("PYTHONPATH", "")]
        ).rstrip(os.pathsep)
        try:
            proc = subprocess.run(cmd, capture_output=True, timeout=UNWRAP_TIMEOUT, env=env,
                                  preexec_fn=_die_with_parent)
        except subprocess.TimeoutExpired:
            raise BakeFailed(f"{mesh.path or 'low-poly'}: xatlas unwrap took longer than "
                             f"{UNWRAP_TIMEOUT} s; give the low-poly UVs") from None
        if proc.returncode != 0 or not dst.exists():
            why = (f"crashed (signal {-proc.returncode})" if proc.returncode < 0
                   else proc.stderr.decode(errors="replace").strip().splitlines()[-1:])
            raise BakeFailed(f"{mesh.path or 'low-poly'}: xatlas unwrap failed ({why}); "
                             "give the low-poly UVs")
        with np.load(dst) as res:
            vmap, faces, uvs = res["vmap"], res["faces"], res["uvs"]
    normals = mesh.normals[vmap] if mesh.normals is not None else None
    return MeshArrays(mesh.positions[vmap], faces, normals, uvs.astype(np.float64),
                      mesh.face_part.copy(), list(mesh.part_names), mesh.path)


#: Temp folders of unwraps are ``bakecli-unwrap-<parent pid>-<random>``.
_FOLDER_PREFIX = "bakecli-unwrap-"


def _die_with_parent() -> None:
    """In the child, before exec: the kernel sends it SIGKILL when the parent dies
    (Linux PR_SET_PDEATHSIG), so a killed bake leaves no xatlas running on."""
    import ctypes
    import signal

    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)


def _sweep_orphaned_folders() -> None:
    """Remove unwrap temp folders whose bake process is gone (a SIGKILL leaves them)."""
    import re
    import shutil

    root = Path(tempfile.gettempdir())
    pattern = re.compile(re.escape(_FOLDER_PREFIX) + r"(\d+)-\w+$")
    try:
        names = os.listdir(root)
    except OSError:
        return
    for name in names:
        m = pattern.match(name)
        if not m or int(m.group(1)) == os.getpid():
            continue
        try:
            os.kill(int(m.group(1)), 0)
            continue  # its bake is alive
        except ProcessLookupError:
            shutil.rmtree(root / name, ignore_errors=True)
        except PermissionError:
            continue  # another user's live process


def _run_xatlas(src: str, dst: str) -> None:
    """Child-process entry: read positions/faces, write vmap/faces/uvs."""
    import xatlas

    with np.load(src) as data:
        positions = data["positions"].astype(np.float32)
        faces = data["faces"].astype(np.uint32)
        resolution, padding = int(data["resolution"]), int(data["padding"])
    atlas = xatlas.Atlas()
    atlas.add_mesh(positions, faces)
    pack = xatlas.PackOptions()
    pack.resolution = resolution
    pack.padding = padding
    pack.bilinear = True
    atlas.generate(xatlas.ChartOptions(), pack)
    vmap, new_faces, uvs = atlas[0]
    np.savez(dst, vmap=vmap.astype(np.int64), faces=new_faces.astype(np.int64),
             uvs=uvs.astype(np.float64))


if __name__ == "__main__":
    _run_xatlas(sys.argv[1], sys.argv[2])
