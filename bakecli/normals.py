"""normals.py: vertex normals of the low- and high-poly, and the ray normals.

All normals are unit vectors in object space, pointing out of the surface (faces are
counter-clockwise seen from outside).
"""

from __future__ import annotations

import math

import numpy as np

from ._numba import device, njit


def face_normals(positions: np.ndarray, faces: np.ndarray, dtype: type = np.float64
                 ) -> np.ndarray:
    """(F, 3) unnormalised face normals: cross(p1 - p0, p2 - p0) in float64, length =
    twice the area, stored as `dtype`. One compiled pass, no (F, 3, 3) temporary (numpy's
    gathers and np.cross took 0.15 s of a 1.3M-face mesh)."""
    out = np.empty((len(faces), 3), dtype)
    _face_normals_kernel(np.ascontiguousarray(positions, np.float64),
                         np.ascontiguousarray(faces, np.int64), out)
    return out


@njit(cache=True, nogil=True)
def _face_normals_kernel(positions, faces, out):  # pragma: no cover - compiled
    for f in range(faces.shape[0]):
        out[f, 0], out[f, 1], out[f, 2] = _face_cross(positions, faces, f)


def face_corner_normals(positions: np.ndarray, faces: np.ndarray,
                        normals: np.ndarray) -> np.ndarray:
    """(F, 3, 3) float32 unit normals per face corner, each facing its face's side.

    A corner whose normal does not face the side its face faces (dot with the face's
    geometric normal <= 0, zero normals included) takes the face's geometric normal.
    Otherwise, inside a triangle whose corners point to opposite sides, the interpolated
    normal passes through zero and flips: on a fold of coincident, opposite faces, or
    with broken normals in a file. Corners of zero-area faces are left as they are.

    positions (V, 3) and faces (F, 3) as everywhere; normals (V, 3) per vertex.
    """
    corners = np.take(np.asarray(normals, np.float32), faces, axis=0)
    _face_side_kernel(np.ascontiguousarray(positions, np.float64),
                      np.ascontiguousarray(faces, np.int64), corners)
    return corners


@njit(cache=True, nogil=True)
def _face_side_kernel(positions, faces, corners):  # pragma: no cover - compiled
    for f in range(faces.shape[0]):
        gx, gy, gz = _face_cross(positions, faces, f)
        g = math.sqrt(gx * gx + gy * gy + gz * gz)
        if g == 0.0:
            continue
        for k in range(3):
            d = corners[f, k, 0] * gx + corners[f, k, 1] * gy + corners[f, k, 2] * gz
            if not d > 0.0:  # also NaN
                corners[f, k, 0] = gx / g
                corners[f, k, 1] = gy / g
                corners[f, k, 2] = gz / g


def faces_with_area(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: faces whose `face_normals` is not exactly zero (float64), computed in
    one compiled pass without the (F, 3) array."""
    return _area_kernel(np.ascontiguousarray(positions, np.float64),
                        np.ascontiguousarray(faces, np.int64))


@njit(cache=True, nogil=True)
def _area_kernel(positions, faces):  # pragma: no cover - compiled
    out = np.zeros(faces.shape[0], np.bool_)
    for f in range(faces.shape[0]):
        gx, gy, gz = _face_cross(positions, faces, f)
        out[f] = gx != 0.0 or gy != 0.0 or gz != 0.0
    return out


@device
def _face_cross(positions, faces, f):  # pragma: no cover - compiled
    """cross(p1 - p0, p2 - p0) of face f, float64 (as `face_normals`), as 3 floats."""
    a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
    e1x = positions[b, 0] - positions[a, 0]
    e1y = positions[b, 1] - positions[a, 1]
    e1z = positions[b, 2] - positions[a, 2]
    e2x = positions[c, 0] - positions[a, 0]
    e2y = positions[c, 1] - positions[a, 1]
    e2z = positions[c, 2] - positions[a, 2]
    return e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x


def weld_positions(positions: np.ndarray) -> np.ndarray:
    """(V,) int64: an id per distinct position, equal for vertices at exactly one point;
    ids are 0..G-1 in order of first appearance.

    Split vertices (UV seams, hard edges) share a position but not an index; welding by
    exact position joins them again. A hash table over the coordinates' bits (with -0.0
    read as 0.0) does it in one pass: 20x faster than sorting at a million vertices.
    """
    p = np.ascontiguousarray(positions, dtype=np.float64) + 0.0  # -0.0 -> 0.0
    ids = np.empty(len(p), np.int64)
    if len(p):
        _weld_kernel(p.view(np.uint64), ids)
    return ids


@njit(cache=True, nogil=True)
def _weld_kernel(bits, ids):  # pragma: no cover
    n = bits.shape[0]
    cap = 1
    while cap < 2 * n:
        cap *= 2
    table = np.full(cap, -1, np.int64)  # slot -> first vertex with that position
    next_id = 0
    for i in range(n):
        x, y, z = bits[i, 0], bits[i, 1], bits[i, 2]
        h = (x * np.uint64(0x9E3779B97F4A7C15)) ^ (y * np.uint64(0xC2B2AE3D27D4EB4F)) ^ (
            z * np.uint64(0x165667B19E3779F9))
        slot = np.int64((h ^ (h >> np.uint64(29))) & np.uint64(cap - 1))
        while True:
            j = table[slot]
            if j < 0:
                table[slot] = i
                ids[i] = next_id
                next_id += 1
                break
            if bits[j, 0] == x and bits[j, 1] == y and bits[j, 2] == z:
                ids[i] = ids[j]
                break
            slot = (slot + 1) & (cap - 1)


def smooth_normals(positions: np.ndarray, faces: np.ndarray, *, weld: bool = True) -> np.ndarray:
    """(V, 3) angle-weighted vertex normals; with `weld`, smoothed across split vertices.

    Each face adds its unit normal times its corner angle to the vertex (the weighting
    that does not depend on how a surface is triangulated).
    """
    key = weld_positions(positions) if weld else np.arange(len(positions))
    acc = np.zeros((len(positions), 3))
    _angle_weighted_kernel(np.ascontiguousarray(positions, np.float64),
                           np.ascontiguousarray(faces, np.int64), key, acc)
    return normalize(acc[key])


@njit(cache=True, nogil=True)
def _angle_weighted_kernel(p, faces, key, acc):  # pragma: no cover
    """acc[key[v]] += unit face normal * interior angle at v, for every corner v."""
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        n0, n1, n2 = _face_cross(p, faces, f)
        ln = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if ln == 0.0:
            continue  # a degenerate face has no direction to give
        n0 /= ln
        n1 /= ln
        n2 /= ln
        corners = (a, b, c)
        for k in range(3):
            v0 = corners[k]
            v1 = corners[(k + 1) % 3]
            v2 = corners[(k + 2) % 3]
            x0 = p[v1, 0] - p[v0, 0]
            x1 = p[v1, 1] - p[v0, 1]
            x2 = p[v1, 2] - p[v0, 2]
            y0 = p[v2, 0] - p[v0, 0]
            y1 = p[v2, 1] - p[v0, 1]
            y2 = p[v2, 2] - p[v0, 2]
            lx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            ly = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
            if lx == 0.0 or ly == 0.0:
                continue
            cos = (x0 * y0 + x1 * y1 + x2 * y2) / (lx * ly)
            ang = math.acos(min(1.0, max(-1.0, cos)))
            kk = key[v0]
            acc[kk, 0] += n0 * ang
            acc[kk, 1] += n1 * ang
            acc[kk, 2] += n2 * ang


def vertex_normals(positions: np.ndarray, faces: np.ndarray,
                   normals: np.ndarray | None = None) -> np.ndarray:
    """(V, 3) unit vertex normals to shade a mesh with: `normals` (the file's) scaled to
    unit length, or, when the file has none, angle-weighted smooth normals welded across
    split vertices (what a DCC shows for an unsmoothed import is not defined; smooth is
    what a baker's users expect of a high-poly)."""
    if normals is None:
        return smooth_normals(positions, faces)
    return normalize(normals)


def averaged_normals(positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(V, 3): the mean of the given normals over all vertices at one position.

    For a hard-edged low-poly this turns the split face normals at an edge into one
    direction between them, so rays from both faces meet without a gap (the
    `--ray-normals averaged` choice).
    """
    return _mean_by_key(weld_positions(positions), normals)


def uv_welded_normals(positions: np.ndarray, uvs: np.ndarray | None,
                      normals: np.ndarray) -> np.ndarray:
    """(V, 3): the mean of the given normals over the vertices at one position with one
    UV (the `--ray-normals hybrid` choice).

    At a hard edge whose UVs are continuous (one texel row sees both faces), the two sides
    get one direction between them, as `averaged_normals`, so the texture has no gap
    there. At a hard edge where the UVs are split too, each side keeps its own normal, as
    `--ray-normals mesh`: rays go straight into each face (no sideways skew of the detail
    on flat faces), and the texels past the island border, which no ray reaches, are
    covered by the padding. The choice is per vertex: where a split edge ends at a corner
    whose UV the faces around it share (a net's corner), that end is averaged. Without UVs,
    this is `averaged_normals`.
    """
    if uvs is None:
        return averaged_normals(positions, normals)
    point = weld_positions(positions).astype(np.float64)
    # one id per distinct (position, u, v): the weld's hash over (position id, u, v) bits
    key = weld_positions(np.column_stack([point, np.asarray(uvs, np.float64)]))
    return _mean_by_key(key, normals)


def ray_normals(positions: np.ndarray, uvs: np.ndarray | None, normals: np.ndarray,
                mode: str) -> np.ndarray:
    """(V, 3) unit ray normals for `--ray-normals MODE`: rays are cast along minus these,
    and displacement moves along them. `normals` are the (V, 3) unit shading normals.

    mode : "averaged" (`averaged_normals`: over all vertices at a position), "hybrid"
        (`uv_welded_normals`: over the vertices at a position with one UV) or "mesh"
        (`normals` themselves).
    """
    if mode == "averaged":
        return averaged_normals(positions, normals)
    if mode == "hybrid":
        return uv_welded_normals(positions, uvs, normals)
    if mode == "mesh":
        return normals
    raise ValueError(f"unknown ray normals {mode!r}")


def _mean_by_key(key: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(V, 3): the normalised sum of `normals` over the vertices with one `key`; where
    opposite normals cancel, each vertex keeps its own."""
    acc = sum_by_key(key, normals, len(key))
    out = normalize(acc[key])
    bad = np.linalg.norm(acc[key], axis=1) < 1e-8
    out[bad] = normals[bad]
    return out


def sum_by_key(key: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n, C) sums of the rows of `values` (m, C) grouped by `key` (m,) in [0, n)."""
    return np.stack([np.bincount(key, values[:, c], minlength=n) for c in
                     range(values.shape[1])], axis=1)


def normalize(v: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v, dtype=np.result_type(v, np.float32)),
                     where=n > 0)
