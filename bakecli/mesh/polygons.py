"""polygons.py: a scene format's polygon meshes (FBX, USD) as bakecli's indexed triangles.

Scene formats store a mesh as polygons over *corners*: each corner names a position and
carries its own normal, UV and colour (FBX's by-polygon-vertex layers, USD's faceVarying
primvars). `corner_part` turns one such mesh, already in world space, into a part:

- polygons of 3 or more corners are triangulated as fans from their first corner,
  polygon by polygon: corners (0, 1, 2), (0, 2, 3), ... (the order OBJ's quads get, and
  the one MikkTSpace then sees); exact for the convex polygons exporters write. Polygons
  of fewer than 3 corners (points, lines) are dropped and counted;
- corners become vertices, one per distinct (position, normal, UV, colour): a hard edge
  or a UV seam stays split, and corners that agree in every value share a vertex (the
  file's own sharing, whatever its index layout); vertices in order of first use;
- a mirroring transform (negative determinant) reverses each triangle's winding, so
  that faces stay counter-clockwise seen from outside.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PolygonMesh:
    """One mesh of a scene in world space, per corner.

    name : the node's (bake groups match it); points : (P, 3) float64 world positions;
    corner_point : (C,) int64 index into points of each corner; counts : (F,) corners of
    each polygon, back to back in the corner arrays; normals / uvs / colors : (C, 3) /
    (C, 2) / (C, 4) float64 per corner or None; face_material : (F,) int32 into
    `material_names` or None; mirrored : the transform's determinant is negative;
    transform : (A, t), applied after the corners are welded (points as p @ A + t,
    normals through A's inverse transpose), or None when points and normals are in
    world space already. Welding the file's own values, before any arithmetic, keeps
    corners that the file shares shared. material_textures : the textures the file names
    for its materials (name -> `textures.MaterialTextures`), carried to the part.
    """

    name: str
    points: np.ndarray
    corner_point: np.ndarray
    counts: np.ndarray
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    colors: np.ndarray | None = None
    face_material: np.ndarray | None = None
    material_names: list[str] | None = None
    mirrored: bool = False
    transform: tuple[np.ndarray, np.ndarray] | None = None
    material_textures: dict = field(default_factory=dict)


@dataclass
class TrianglePart:
    """A `PolygonMesh` as indexed triangles (`corner_part`): positions (V, 3), faces
    (T, 3) int64, normals / uvs / colors per vertex or None, face_material (T,) or None,
    the polygons dropped for having fewer than 3 corners, and the textures the file
    names for its materials (name -> `textures.MaterialTextures`, the mesh's)."""

    name: str
    positions: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    uvs: np.ndarray | None
    colors: np.ndarray | None
    face_material: np.ndarray | None
    material_names: list[str] | None
    dropped: int
    material_textures: dict = field(default_factory=dict)


def fan_triangles(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) corner indices of the fans of polygons with `counts` corners each (their
    corners back to back), and the polygon of each triangle; polygons of fewer than 3
    corners give none."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.cumsum(counts) - counts
    n_tri = np.maximum(counts - 2, 0)
    first = np.repeat(starts, n_tri)
    j = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    tri = np.stack([first, first + j + 1, first + j + 2], axis=1)
    return tri, np.repeat(np.arange(len(counts)), n_tri)


def weld(columns: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(vertex of each row, first row of each vertex) for rows equal in every column's
    bytes (-0.0 read as 0.0); vertices numbered in order of their first row. `columns`:
    (C, k) arrays. One pass of a hash table in C (bakecli/_c/bakecli_weld.c): 0.05 s for
    3.9M corners, where np.unique of the rows as bytes took 8.9 s."""
    from .._c.library import library

    rows = np.ascontiguousarray(np.concatenate(
        [np.asarray(c, dtype=np.float64).reshape(len(c), -1) for c in columns], axis=1))
    rows[rows == 0] = 0.0  # -0.0 and 0.0 are one value
    n, k = rows.shape
    vertex = np.empty(n, np.int64)
    first = np.empty(n, np.int64)
    count = library().bakecli_weld(rows.ctypes.data, n, k, vertex.ctypes.data,
                                   first.ctypes.data) if n else 0
    if count < 0:
        raise MemoryError(f"no memory to weld {n} corners")
    return vertex, first[:count].copy()


def corner_part(mesh: PolygonMesh) -> TrianglePart:
    """`mesh` as indexed triangles (the rules are the module docstring's)."""
    tri, polygon = fan_triangles(mesh.counts)
    if (np.asarray(mesh.counts) >= 3).all():
        used = slice(None)
    else:  # corners of dropped polygons make no vertex
        mask = np.zeros(len(mesh.corner_point), dtype=bool)
        mask[tri.ravel()] = True
        used = np.flatnonzero(mask)
    columns = [mesh.corner_point[used].astype(np.float64)]
    columns += [a[used] for a in (mesh.normals, mesh.uvs, mesh.colors) if a is not None]
    vertex, first = weld(columns)
    corner_vertex = np.full(len(mesh.corner_point), -1, dtype=np.int64)
    corner_vertex[used] = vertex
    faces = corner_vertex[tri]
    if mesh.mirrored:
        faces = faces[:, [0, 2, 1]]
    source = first if isinstance(used, slice) else used[first]

    def per_vertex(a):
        return None if a is None else np.ascontiguousarray(a[source], dtype=np.float64)

    material = None if mesh.face_material is None else mesh.face_material[polygon]
    positions = mesh.points[mesh.corner_point[source]]
    normals = per_vertex(mesh.normals)
    if mesh.transform is not None:
        a, t = mesh.transform
        positions = positions @ a + t
        if normals is not None:
            normals = unit_rows(normals @ np.linalg.inv(a).T)
    return TrianglePart(mesh.name, np.ascontiguousarray(positions), faces, normals,
                        per_vertex(mesh.uvs), per_vertex(mesh.colors), material,
                        mesh.material_names, int((np.asarray(mesh.counts) < 3).sum()),
                        dict(mesh.material_textures))


def unit_rows(v: np.ndarray) -> np.ndarray:
    """Rows of `v` scaled to length 1 (a zero row stays zero)."""
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)
