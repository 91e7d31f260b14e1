"""fbx.py: FBX meshes (binary and ASCII, FBX 6 and 7) read with ufbx, as world-space parts.

ufbx (github.com/ufbx/ufbx, v0.23.0, MIT; vendored in bakecli/_c/ufbx/ and called
through bakecli/_c/bakecli_fbx.c) was chosen after measuring the Python packages built
on it and on Assimp: ufbx's own PyPI bindings (``ufbx`` 0.0.5) read the bench FBX in
0.9 s but crash the process (a segfault) whenever a wrapper object outlives its scene
(at exit, in a garbage collection, under cProfile), and copy index lists element by
element (0.7 s per 3.9M indices); pyufbx 0.0.7 returns float32 arrays only; pufbx is an
animation-first source package; assimp_py triangulates and welds on its own terms. Through
our front end ufbx reads binary and ASCII FBX at float64 with every layer a bake needs
(positions, split normals per polygon vertex, every UV set by name, colour sets,
per-face materials, node transforms with FBX's pivots and geometric transforms), and
under a memory limit (hostile files fail with its reason, in bounded memory).

What a part is: each node with a mesh (an instanced mesh gives one part per node),
named after the node; positions through the node's geometry-to-world matrix, normals
through its inverse transpose. The scene is converted on load to bakecli's convention
for scene formats: right-handed, +Y up, metres (ufbx's space conversion from the file's
axes and unit scale; a Blender export, Z up under a root rotation and in centimetres,
reads as the mesh Blender held, Y up as its OBJ export writes it). Polygons are
triangulated as fans and corners welded where every layer agrees (`polygons.py`).

Warned about, never baked: animation (the rest pose is read), skinning and blend shapes
(the undeformed mesh is read), NURBS and curves, and point or line faces. Refused: what
ufbx cannot read (its reason, one line), a file without meshes. External files (textures,
caches) are never opened here; the base colour and normal-map textures a material names
are found beside the file, or embedded in it (`_texture_ref`), for a bake that reads
them.
"""

from __future__ import annotations

import ctypes
import logging
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from .polygons import PolygonMesh, TrianglePart, corner_part

log = logging.getLogger("bakecli")


#: The most memory ufbx may allocate for one file (its temporary and its result
#: allocator each): 8 bytes per byte of file and 256 MiB besides, the size of a large
#: export's scene, so that a file whose counts are absurd fails instead of swapping.
def _memory_limit(path: Path) -> int:
    return 8 * path.stat().st_size + (256 << 20)


def _as_array(values: np.ndarray) -> int:
    """The address of a C-contiguous array, for ctypes."""
    return values.ctypes.data


def _scene_features(scene) -> list[str]:
    """What the file holds that a bake reads nothing of, worded for the warning."""
    found = []
    if scene.animated_stacks:
        found.append(f"animation ({scene.animated_stacks} take(s); the rest pose is read)")
    if scene.skins:
        found.append("skinning (the bind-pose mesh is read)")
    if scene.blend_shapes:
        found.append("blend shapes (the base mesh is read)")
    if scene.nurbs:
        found.append(f"{scene.nurbs} NURBS surface(s) or curve(s) (not meshes: not read)")
    return found


def _name(lib, handle, i: int, what: int, k: int = 0) -> str | None:
    raw = lib.bakecli_fbx_name(handle, i, what, k)
    return None if raw is None else raw.decode("utf-8", "replace")


def _node_mesh(lib, handle, i: int, uv_set: str | None, path: Path, role: str
               ) -> PolygonMesh:
    """Mesh node i in world space, per corner."""
    from .._c.library import FbxMesh

    info = FbxMesh()
    lib.bakecli_fbx_info(handle, i, ctypes.byref(info))
    name = _name(lib, handle, i, 0) or f"mesh_{i}"
    sets = [_name(lib, handle, i, 1, k) for k in range(info.uv_sets)]
    if uv_set is None:
        uv_index = 0 if sets else -1
    elif uv_set in sets:
        uv_index = sets.index(uv_set)
    else:
        listed = ", ".join(repr(s) for s in sets) or "none"
        raise InputError(f"{role}: mesh {name!r} has no UV set {uv_set!r} (its sets: "
                         f"{listed})", path)
    c, f = info.corners, info.faces
    points = np.empty((info.points, 3))
    corner_point = np.empty(c, np.int64)
    normals = np.empty((c, 3)) if info.has_normals else None
    uvs = np.empty((c, 2)) if uv_index >= 0 else None
    colors = np.empty((c, 4)) if info.color_sets else None
    counts, begins = np.empty(f, np.int64), np.empty(f, np.int64)
    material = np.empty(f, np.int32) if info.materials else None
    arrays = [points, corner_point, normals, uvs, colors, counts, begins, material]
    ok = lib.bakecli_fbx_fill(handle, i, uv_index,
                              *(None if a is None else _as_array(a) for a in arrays))
    if not ok:
        raise InputError(f"{role}: mesh {name!r} could not be read", path)
    a = np.array(info.a[:9]).reshape(3, 3)
    t = np.array(info.a[9:12])
    det = float(np.linalg.det(a))
    if not (np.isfinite(a).all() and np.isfinite(t).all() and abs(det) > 1e-30):
        raise InputError(f"{role}: node {name!r} has a singular or non-finite transform",
                         path)
    starts = np.cumsum(counts) - counts
    corners = (slice(None) if np.array_equal(begins, starts) and counts.sum() == c else
               np.repeat(begins - starts, counts) + np.arange(counts.sum()))
    names = None
    if material is not None:
        names = [_name(lib, handle, i, 2, k) or "" for k in range(info.materials)]
        material = np.clip(material, 0, len(names) - 1)
    return PolygonMesh(name, points, corner_point[corners], counts,
                       None if normals is None else normals[corners],
                       None if uvs is None else uvs[corners],
                       None if colors is None else colors[corners], material, names,
                       det < 0, (a, t), _material_textures(lib, handle, i, names or [], path))


def _material_textures(lib, handle, i: int, names: list[str], path: Path) -> dict:
    """The textures mesh node i's materials name (name -> `textures.MaterialTextures`):
    each one's base colour (PBR base colour, else FBX diffuse colour) and normal map, as
    `_texture_ref` finds them."""
    from .textures import MaterialTextures

    out = {}
    for k, name in enumerate(names):
        refs = [_texture_ref(lib, handle, i, k, slot, path) for slot in (0, 1)]
        if name and name not in out and any(refs):
            out[name] = MaterialTextures(refs[0], refs[1])
    return out


def _texture_ref(lib, handle, i: int, k: int, slot: int, path: Path):
    """A `textures.TextureRef` of material k's file texture in `slot` (0 base colour, 1
    normal map), or None for none: its relative file name inside the FBX's folder, else
    the file of its absolute name's base name there (an export names the artist's own
    absolute paths), else the image embedded in the FBX (its bytes copied out of the
    scene); a problem when none of these is there."""
    import re

    from .textures import TextureRef, inside_folder

    relative = _name(lib, handle, i, 4 + 2 * slot, k) or ""
    absolute = _name(lib, handle, i, 5 + 2 * slot, k) or ""
    if not relative and not absolute:
        return None
    problem = None
    for name in dict.fromkeys(n for n in (relative, re.split(r"[\\/]", absolute)[-1]) if n):
        found, why = inside_folder(path.parent, name)
        if found:
            return TextureRef(str(path), name, path=found)
        problem = problem or why
    size = ctypes.c_int64(0)
    content = lib.bakecli_fbx_texture_content(handle, i, k, slot, ctypes.byref(size))
    if content and size.value > 0:
        return TextureRef(str(path), f"{relative or absolute} (embedded)",
                          data=ctypes.string_at(content, size.value))
    return TextureRef(str(path), relative or absolute, problem=problem)


def read_fbx(path: Path, role: str = "mesh", uv_set: str | None = None
             ) -> list[TrianglePart]:
    """The meshes of an FBX file as triangle parts, one per node with a mesh, in the
    scene's node order (see the module docstring). Raises `InputError` naming the file
    for what ufbx cannot read and for a file without meshes."""
    from .._c.library import FbxScene, fbx_library
    from ..fsnames import library_path

    lib = fbx_library()
    error = ctypes.create_string_buffer(512)
    with library_path(path) as name:
        handle = lib.bakecli_fbx_load(os.fsencode(name), _memory_limit(path), error, 512)
    if not handle:
        reason = error.value.decode("utf-8", "replace").strip() or "unknown error"
        raise InputError(f"cannot read {role}: not a valid FBX file ({reason[:200]})", path)
    try:
        scene = FbxScene()
        lib.bakecli_fbx_scene(handle, ctypes.byref(scene))
        for what in _scene_features(scene):
            log.warning("%s: %s holds %s", path, role, what)
        meshes = [_node_mesh(lib, handle, i, uv_set, path, role) for i in range(scene.meshes)]
    finally:
        lib.bakecli_fbx_free(handle)
    parts = [corner_part(m) for m in meshes]
    dropped = sum(p.dropped for p in parts)
    if dropped:
        log.warning("%s: %s has %d point or line faces (fewer than 3 corners); not read",
                    path, role, dropped)
    return [p for p in parts if len(p.faces)]
