"""warmup.py: compile every kernel once, e.g. while building a CI image (`bakecli warmup`).

A bake's first run on a machine compiles bakecli's numba kernels (seconds to tens of
seconds on a small machine); later runs load them from the kernel cache (_numba.py). This
module pays that once: it bakes a small synthetic pair (a UV-mapped 8 x 8 grid under a
rippled 64 x 64 grid, both in memory, written to a temp folder) through every compiled
path a command takes, and reports how many kernels it compiled and how many it found
cached:

- the fused tile pass (default bake: three maps, EXR);
- the staged path (``hit="nearest"``, debug-ray maps, PNG at 8 and 16 bits);
- the hit attributes (curvature and position maps: the curvature estimate and weld);
- the high-poly's textures (a texture map, and normal-map transfer from 8- and 16-bit
  normal maps: their decode kernel);
- ``convert`` both ways (object -> tangent, tangent -> object).

Nothing outside the temp folder and the kernel cache is written.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: bakecli modules holding kernels (imported by `warm_up`, then searched for dispatchers).
#: (tangents.py has none: MikkTSpace is compiled C, built at install or on first use.)
KERNEL_MODULES = ("barycentric", "convert", "curvature", "embree", "hightextures", "normals",
                  "padding", "rasterize", "raygen", "shading", "tilepass")


@dataclass(frozen=True)
class WarmupReport:
    """What `warm_up` did.

    Attributes
    ----------
    cache_dir : the kernel cache folder (`_numba.cache_dir`).
    kernels : compiled specialisations in this process after the warm-up.
    compiled : of those, compiled now (not in the cache before).
    loaded : of those, loaded from the cache.
    seconds : wall time of the warm-up.
    """

    cache_dir: str
    kernels: int
    compiled: int
    loaded: int
    seconds: float

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _grid(n: int, z: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n x n quad grid over [0, 1]^2, height z(x, y): (positions, faces, uvs)."""
    t = np.linspace(0.0, 1.0, n + 1)
    x, y = np.meshgrid(t, t)
    positions = np.stack([x.ravel(), y.ravel(), z(x, y).ravel()], axis=1)
    i = np.arange(n)
    a = (i[None, :] + (n + 1) * i[:, None]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1),
                            np.stack([a, a + n + 2, a + n + 1], 1)])
    return positions, faces, positions[:, :2].copy()


def warm_up(threads: int | None = None) -> WarmupReport:
    """Compile (or load) every kernel of bakecli's commands; see the module docstring.

    Raises `BakeError` if a warm-up bake fails (it should not: that is a bug).
    """
    import importlib

    from . import _numba
    from .convert import convert_normal_map
    from .mesh.meshio import MeshArrays, write_mesh
    from .pipeline import bake
    from .settings import BakeSettings

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bakecli-warmup-") as tmp:
        folder = Path(tmp)
        pos, faces, uvs = _grid(8, lambda x, y: 0.0 * x)
        flat = MeshArrays(pos, faces, normals=np.tile([0.0, 0.0, 1.0], (len(pos), 1)),
                          uvs=uvs)
        pos, faces, _ = _grid(64, lambda x, y: 0.01 * np.sin(9 * x) * np.sin(7 * y))
        low = write_mesh(flat, folder / "warm_low.obj")
        high = write_mesh(MeshArrays(pos, faces), folder / "warm_high.obj")
        common = {"size": (64, 64), "samples": 4, "threads": threads}
        runs = [
            BakeSettings(**common),
            BakeSettings(**common, hit="nearest", debug_rays=True, format="png"),
            BakeSettings(**common, format="png", bit_depth=8),
            BakeSettings(**common, maps=("normal-tangent", "curvature", "position")),
        ]
        for n, settings in enumerate(runs):
            bake(low, [high], settings, out_dir=folder / f"maps{n}")
        # the high-poly's textures: a colour texture and normal maps of 8 and 16 bits
        # (their decode kernel compiles per code type)
        textured = write_mesh(MeshArrays(pos, faces, uvs=pos[:, :2] * 2),
                              folder / "warm_high_uv.obj")
        from .imagefile import write_image

        grey = np.full((4, 4, 3), 128, np.uint8)
        write_image(folder / "color.png", grey)
        for bits, dtype in ((8, np.uint8), (16, np.uint16)):
            nmap = folder / f"normal{bits}.png"
            write_image(nmap, np.full((4, 4, 3), np.iinfo(dtype).max // 2 + 1, dtype))
            bake(low, [textured], BakeSettings(**common, maps=("normal-tangent", "texture"),
                                               texture=str(folder / "color.png"),
                                               high_normal_map=str(nmap)),
                 out_dir=folder / f"textured{bits}")
        from .imagefile import read_image

        obj = read_image(folder / "maps0" / "warm_low_normal_object.exr")[0]
        tan, _ = convert_normal_map(obj[..., :3], flat, "tangent")
        convert_normal_map(tan, flat, "object")
    compiled = loaded = kernels = 0
    for name in KERNEL_MODULES:
        module = importlib.import_module(f"bakecli.{name}")
        for obj in vars(module).values():
            dispatcher = _dispatcher_of(obj)
            if dispatcher is None or getattr(dispatcher, "py_func", None) is None:
                continue
            if dispatcher.py_func.__module__ != module.__name__:
                continue  # imported from another module: counted there
            stats = dispatcher.stats
            kernels += len(dispatcher.overloads)
            compiled += sum(stats.cache_misses.values())
            loaded += sum(stats.cache_hits.values())
    return WarmupReport(str(_numba.cache_dir()), kernels, compiled, loaded,
                        round(time.perf_counter() - t0, 3))


def _dispatcher_of(obj: Any) -> Any:
    """The numba dispatcher behind `obj` (an `_numba.njit` wrapper that has compiled, or a
    dispatcher itself), else None."""
    from numba.core.dispatcher import Dispatcher

    if isinstance(obj, Dispatcher):
        return obj
    get = getattr(obj, "dispatcher", None)
    if callable(get) and getattr(obj, "py_func", None) is not None:
        return get()
    return None
