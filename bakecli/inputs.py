"""inputs.py: the bake's first stage: the cheap checks before a long load (memory), then
the meshes (low-poly, high-poly files combined, cage), each checked as it loads.

The memory check estimates the bake's buffers from its settings alone and refuses a bake
the machine cannot hold (exit 1, `BakeFailed`) before any file is read; the machine's
figures are system.py's.
"""

from __future__ import annotations

import os

import numpy as np

from .errors import BakeFailed, InputError
from .maps import KINDS
from .mesh.meshio import MeshArrays, combine, load_mesh, validate_mesh
from .settings import BakeSettings
from .system import address_space_left, available_cores, available_memory

#: Memory a streamed bake's writers hold beyond the per-texel arrays (see check_memory).
STREAM_RESERVE = 256 * 2**20


def memory_needed(settings: BakeSettings, streamed: list[str],
                  sizes: list[tuple[int, int]] | None = None) -> int:
    """Bytes a bake needs, estimated: per-texel arrays of the maps kept whole (the maps
    in `streamed` hold a few bands of rows, counted with the tiles), an encoded copy of
    one map for writing, and a fixed part for tiles, BVH and interpreter. `sizes`: a
    --udim bake's tiles, whose kept maps all live until the end (the whole asset's
    height range is known only then): their texels are summed."""
    texels = sum(w * h for w, h in sizes) if sizes else settings.size[0] * settings.size[1]
    per_texel = 2 + 4  # coverage/hit masks, counts, debug
    kept = [name for name in settings.maps if name not in streamed]
    for name in kept:
        per_texel += 4 * KINDS[name].channels  # float32 sums
    if kept:
        per_texel += max(per_texel // 2, 4)  # encoded copy for writing, one map at a time
    need = texels * per_texel + 512 * 2**20  # + tiles, BVH and interpreter
    if streamed:
        # the band writers (OpenImageIO's EXR/PNG writers and their threads) and the rows
        # awaiting padding: at 8K this estimate was 0.9 GiB without it, the peak RSS 1.0-1.15
        need += STREAM_RESERVE
    return need


def check_memory(settings: BakeSettings, streamed: list[str] = (),
                 sizes: list[tuple[int, int]] | None = None) -> None:
    """Fail up front when the map buffers alone would not fit in the machine's memory.
    The maps in `streamed` are written as they are baked: they hold a few bands of rows
    (mapstream.py), counted with the tiles. `sizes`: a --udim bake's tile sizes, once
    its UVs are read (`memory_needed`).

    Raises `BakeFailed` (exit 1: the same bake can run on a bigger machine) with the
    estimate and the memory available, instead of being killed by the OOM killer halfway.
    """
    w, h = settings.size
    what = f"a {len(sizes)}-tile UDIM" if sizes else f"a {w}x{h}"
    need = memory_needed(settings, streamed, sizes)
    avail = available_memory()
    if avail and need > avail:
        raise BakeFailed(
            f"{what} bake of {', '.join(settings.maps)} needs about {need / 2**30:.1f} GiB "
            f"of memory; this machine has {avail / 2**30:.1f} GiB available"
        )
    # Under ulimit -v, address space runs out, not RSS: the libraries, the writers' threads
    # and their malloc arenas reserve it whether or not the maps stream. A streamed 4096 bake
    # under 1.4 GB passed the streamed estimate and aborted ("cannot allocate memory for
    # thread-local data"), so the limit is held to the estimate of maps kept whole.
    need = memory_needed(settings, [], sizes)
    space = address_space_left(settings.threads or available_cores())
    if space is not None and need > space:
        raise BakeFailed(
            f"{what} bake of {', '.join(settings.maps)} needs about {need / 2**30:.1f} GiB "
            f"of memory; the address-space limit (ulimit -v) leaves {space / 2**30:.2f} GiB"
        )


MeshInput = str | os.PathLike | MeshArrays


def load_inputs(low: MeshInput, high: MeshInput | list, settings: BakeSettings
                ) -> tuple[MeshArrays, MeshArrays, MeshArrays | None]:
    """(low-poly, high-poly, cage or None), loaded (`meshio.load_mesh`) or taken as given;
    a mesh built in memory gets the checks a file gets on load."""
    low_mesh = low if isinstance(low, MeshArrays) else load_mesh(
        low, role="low-poly", uv_set=settings.uv_set)
    if low_mesh.path:
        refuse_flat_low_poly(low_mesh)  # before the high-poly's long load
    high_mesh = _load_high(high)
    cage_mesh = load_mesh(settings.cage, role="cage") if settings.cage else None
    for mesh, role in ((low_mesh, "low-poly"), (high_mesh, "high-poly")):
        if mesh.path == "":  # built in memory: give it the checks a file gets on load
            validate_mesh(mesh, role)
    if not low_mesh.path:
        refuse_flat_low_poly(low_mesh)
    return low_mesh, high_mesh, cage_mesh


#: A triangle has no area when twice its area is at most this fraction of its longest
#: edge squared: its corners are collinear (or two are one) to within float precision,
#: whatever the mesh's scale.
FLAT_TRIANGLE = 1e-12
#: Faces judged at a time (bounded temporaries; a real low-poly stops at the first block).
_FLAT_BLOCK = 1 << 16


def refuse_flat_low_poly(low: MeshArrays) -> None:
    """`InputError` naming the low-poly when none of its triangles has an area
    (`FLAT_TRIANGLE`): collinear or repeated corners everywhere. Rays start from the
    low-poly's surface, and such a mesh has none: the bake cast every ray along a line
    and failed with "100% of rays missed ... try larger --front/--rear", a remedy that
    cannot help. Some flat triangles among others are tolerated (they own no texels)."""
    for start in range(0, len(low.faces), _FLAT_BLOCK):
        tri = low.positions[low.faces[start: start + _FLAT_BLOCK]]
        edges = tri[:, [1, 2, 0]] - tri
        with np.errstate(all="ignore"):  # finite positions; their products may overflow
            twice_area = np.linalg.norm(np.cross(edges[:, 0], -edges[:, 2]), axis=1)
            longest = (edges ** 2).sum(axis=2).max(axis=1)
            if (twice_area > FLAT_TRIANGLE * longest).any():
                return
    n = len(low.faces)
    raise InputError(f"the low-poly's {'triangle has' if n == 1 else f'{n:,} triangles have'} "
                     "no area (collinear or repeated corners): there is no surface to bake "
                     "onto", low.path or None)


def _load_high(high: MeshInput | list) -> MeshArrays:
    """The high-poly as one mesh: a `MeshArrays`, a path, or a list of either (combined;
    each file's parts keep their names)."""
    items = list(high) if isinstance(high, (list, tuple)) else [high]
    if not items:
        raise InputError("no high-poly mesh given")
    meshes = [h if isinstance(h, MeshArrays) else load_mesh(h, role="high-poly")
              for h in items]
    return meshes[0] if len(meshes) == 1 else combine(meshes, meshes[0].path)
