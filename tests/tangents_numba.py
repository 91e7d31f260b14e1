"""
tangents_numba.py (tests only)
------------------------------

bakecli's former MikkTSpace, a numba reproduction of mikktspace.c (bakecli/tangents.py
up to commit bead5d8, unchanged but for its imports), kept as the tests' reference for
the "mikktspace-blender" basis: bakecli now runs mikktspace.c itself (bakecli/_c/), and
its one option, pairing every twin edge, is checked against `_edge_neighbors` here, the
rule it was defined by. Its "mikktspace" basis is checked against the untouched
reference (tests/mikkref.py), which makes it a reference at all.

The former module docstring follows.


tangents.py
-----------

MikkTSpace tangent frames, per face corner, matching ``genTangSpaceDefault`` of the
reference implementation (mmikk/MikkTSpace, ``mikktspace.c``) corner by corner.

Contract
========
* Input and output are **per corner**: corner ``k`` of triangle ``f``. Nothing is ever
  re-indexed, merged or reordered on the way out; corners that the algorithm welds together
  internally still get their own output slot.
* Each corner gets a **unit tangent** ``T`` (float32) and a **sign** ``s`` (+1 or -1, float32)
  that says whether the UV mapping keeps or flips orientation there. Exception, as in the
  reference: a corner whose accumulated u-direction is parallel to its normal (nothing is
  left after projecting it into the normal's plane) gets ``T = (0, 0, 0)``.
* The bitangent is never stored: ``B = s * cross(N, T)``, with ``N`` the corner normal that
  was passed in.
* A baker must use the inverse transform that MikkTSpace assumes. Per texel, interpolate the
  per-corner ``N`` and ``T`` barycentrically **without renormalising** them, then form
  ``B = s * cross(N, T)``. A tangent-space normal ``t`` maps to object space as
  ``normalize(t.x * T + t.y * B + t.z * N)``. Going the other way (object -> tangent), use the
  rows ``cross(B, N)``, ``cross(N, T)`` and ``cross(T, B)`` (the adjugate of ``[T B N]``),
  each scaled by ``sign(det([T B N]))``, then normalise the result.

Method
======
The reference is followed step by step, in float32 like the C code, so that its discrete
decisions (welds, orientation, degeneracy, edge pairing, grouping) come out the same and the
output is bit-identical to ``mikktspace.c`` (tested against the compiled reference on the
shared vectors and on randomised non-manifold, seamed and mirrored meshes):

1. weld corners whose position, normal and UV are all exactly equal (float ``==``), with
   the reference's representative ids ``4*f + k`` (its hash grid along the longest axis
   and recursive split, ``GenerateSharedVerticesIndexList``): the ids decide step 4;
2. mark triangles with two coinciding positions as degenerate and set them aside;
3. per remaining triangle, the normalised first order derivatives ``vOs`` (d position / d u)
   and ``vOt`` (d position / d v), the orientation flag (signed UV area > 0) and the
   "group with anything" flag for triangles whose UV derivatives are unusable;
4. pair triangles across shared (welded) edges exactly as ``BuildNeighborsFast`` does: its
   seeded quicksort of the edges by smaller id, the sub-sorts by larger id and by triangle
   that skip the last bucket, and the pairing that looks for a twin only among directly
   following entries with the same id pair. A twin separated from its edge in that
   unsorted last bucket stays unpaired, so the vertices on it get two groups where a full
   pairing (Blender's C++ port, for one) would give one;
5. around every vertex, group the triangles reachable across shared edges with the same UV
   orientation (the reference's ``Build4RuleGroups``);
6. per group, split into sub-groups by comparing projected ``vOs``/``vOt`` directions against
   the reference's threshold, accumulate the tangent projected into the normal's plane
   (``T - (N.T) N``), weighted by the corner angle, and normalise it;
7. degenerate triangles copy the frame of the first healthy corner welded to theirs
   (``DegenEpilogue``).

Only triangles are supported, so the reference's quad handling (split diagonal, forced
shared orientation, one-degenerate-triangle quads) never applies. Inputs are assumed finite
(the loaders refuse NaN and infinite coordinates); the reference's handling of NaN positions
in its weld grid is not reproduced. The sequential parts (weld, edge sort and pairing,
group walking, sub-grouping) are numba kernels; everything else is numpy.
"""

from __future__ import annotations

import numba
import numpy as np

from bakecli.settings import TANGENT_BASES

__all__ = ["corner_tangents"]

# MikkTSpace computes in single precision; so do we, to make the same discrete decisions.
_F32 = np.float32

# The reference's NotZero(): |x| > FLT_MIN (smallest normal float32), not an epsilon.
_FLT_MIN = _F32(np.finfo(np.float32).tiny)

# genTangSpaceDefault() uses an angular threshold of 180 degrees; the C code evaluates
# (float)cos(180 * (float)pi / 180), which is exactly -1.0f. Sub-groups therefore only split
# where two projected derivative directions are exactly opposite (cosine <= -1 in float32).
_THRESHOLD_COS = _F32(np.cos(np.float64(_F32(_F32(180.0) * _F32(np.pi)) / _F32(180.0))))

# Frame of a corner that no group reached: the reference initialises every tangent space to
# vOs = +X, and its zeroed orientation flag reads as sign -1.
_DEFAULT_TANGENT = np.array([1.0, 0.0, 0.0], dtype=np.float32)
_DEFAULT_SIGN = _F32(-1.0)


# --------------------------------------------------------------------------------------------
# float32 vector helpers (operation order as in the C code, so rounding matches)
# --------------------------------------------------------------------------------------------


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product ``a.x*b.x + a.y*b.y + a.z*b.z``, summed left to right.

    Parameters
    ----------
    a, b : (..., 3) float32

    Returns
    -------
    (...,) float32
    """
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _not_zero_vec(v: np.ndarray) -> np.ndarray:
    """The reference's VNotZero(): any component with magnitude above FLT_MIN.

    Parameters
    ----------
    v : (..., 3) float32

    Returns
    -------
    (...,) bool
    """
    return (np.abs(v) > _FLT_MIN).any(axis=-1)


def _normalize_nonzero(v: np.ndarray) -> np.ndarray:
    """Normalise rows that are not (near) zero, as ``v * (1 / |v|)``; leave the others as is.

    Parameters
    ----------
    v : (..., 3) float32

    Returns
    -------
    (..., 3) float32
    """
    keep = _not_zero_vec(v)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        scaled = v * (_F32(1.0) / np.sqrt(_dot(v, v)))[..., None]
    return np.where(keep[..., None], scaled, v)


def _project_to_plane(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Remove the component of ``v`` along the (unit) normal: ``v - (n.v) n``.

    Parameters
    ----------
    v, n : (..., 3) float32

    Returns
    -------
    (..., 3) float32
    """
    return v - _dot(n, v)[..., None] * n


# --------------------------------------------------------------------------------------------
# Stage 1-2: welding and degenerate triangles
# --------------------------------------------------------------------------------------------


#: mikktspace.c's weld grid: 2048 cells along the bounding box's longest axis.
_WELD_CELLS = 2048
#: mikktspace.c's INTERNAL_RND_SORT_SEED, the seed of its quicksorts.
_SORT_SEED = 39871946


def _weld_cells(positions: np.ndarray) -> np.ndarray:
    """The weld grid cell of every corner, as mikktspace.c's FindGridCell computes it.

    The axis is the bounding box's longest (x on ties, then z over y as the C code's
    comparisons fall); the cell is ``(int)(2048 * ((p - min) / (max - min)))`` in float32,
    clamped to [0, 2047]. A NaN quotient (a flat box) lands in cell 0, as the x86
    conversion of NaN to int (INT_MIN) is clamped there.

    Parameters
    ----------
    positions : (C, 3) float32, corner ``3*f + k`` (mikktspace.c's index ``4*f + k``)

    Returns
    -------
    (C,) int64
    """
    lo = positions.min(axis=0)
    hi = positions.max(axis=0)
    dim = hi - lo
    axis = 0
    if dim[1] > dim[0] and dim[1] > dim[2]:
        axis = 1
    elif dim[2] > dim[0]:
        axis = 2
    f_min, f_max = lo[axis], hi[axis]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        index = _F32(_WELD_CELLS) * ((positions[:, axis] - f_min) / (f_max - f_min))
    index = np.where(np.isfinite(index), index, _F32(-1.0))
    return np.clip(np.trunc(index), 0, _WELD_CELLS - 1).astype(np.int64)


@numba.njit(cache=True)
def _same_corner(pos, nrm, uv, a, b):  # pragma: no cover - compiled
    """Position, normal and UV of corners `a` and `b` all equal (float ==)."""
    return (pos[a, 0] == pos[b, 0] and pos[a, 1] == pos[b, 1] and pos[a, 2] == pos[b, 2]
            and nrm[a, 0] == nrm[b, 0] and nrm[a, 1] == nrm[b, 1] and nrm[a, 2] == nrm[b, 2]
            and uv[a, 0] == uv[b, 0] and uv[a, 1] == uv[b, 1])


@numba.njit(cache=True)
def _corner_of_index(index):  # pragma: no cover - compiled
    """mikktspace.c's vertex index ``4*f + k`` -> bakecli's corner ``3*f + k``."""
    return (index >> 2) * 3 + (index & 3)


@numba.njit(cache=True)
def _merge_cell(pos, nrm, uv, members, rep):  # pragma: no cover - compiled
    """mikktspace.c's MergeVertsFast on one grid cell, in place on `rep`.

    `members` (corner indices, in increasing order as the C hash table holds them) is
    split recursively at the middle of its widest axis, with the C code's exact
    two-sided partition (it decides the order entries end up in). A range whose middle
    is not strictly inside its extent is a leaf: each entry takes the representative of
    the first earlier entry of the leaf with equal position, normal and UV. Sub-ranges
    are disjoint and a leaf reads only its own entries, so the stack order does not
    matter. A range whose middle is not finite (NaN coordinates) welds nothing.
    """
    order = members.copy()
    stack = np.empty((2 * order.shape[0] + 2, 2), np.int64)
    stack[0, 0] = 0
    stack[0, 1] = order.shape[0] - 1
    top = 1
    half = np.float32(0.5)
    while top > 0:
        top -= 1
        lo_i = stack[top, 0]
        hi_i = stack[top, 1]
        vmin = pos[order[lo_i]].copy()
        vmax = vmin.copy()
        for e in range(lo_i + 1, hi_i + 1):
            for c in range(3):
                v = pos[order[e], c]
                if vmin[c] > v:
                    vmin[c] = v
                if vmax[c] < v:
                    vmax[c] = v
        dx = vmax[0] - vmin[0]
        dy = vmax[1] - vmin[1]
        dz = vmax[2] - vmin[2]
        ch = 0
        if dy > dx and dy > dz:
            ch = 1
        elif dz > dx:
            ch = 2
        sep = half * (vmax[ch] + vmin[ch])
        if not np.isfinite(sep):
            continue
        if sep >= vmax[ch] or sep <= vmin[ch]:
            for e in range(lo_i, hi_i + 1):
                i = order[e]
                for e2 in range(lo_i, e):
                    i2 = order[e2]
                    if _same_corner(pos, nrm, uv, _corner_of_index(rep[i]),
                                    _corner_of_index(rep[i2])):
                        rep[i] = rep[i2]
                        break
            continue
        left = lo_i
        right = hi_i
        while left < right:
            ready_left = False
            ready_right = False
            while not ready_left and left < right:
                ready_left = not (pos[order[left], ch] < sep)
                if not ready_left:
                    left += 1
            while not ready_right and left < right:
                ready_right = pos[order[right], ch] < sep
                if not ready_right:
                    right -= 1
            if ready_left and ready_right:
                tmp = order[left]
                order[left] = order[right]
                order[right] = tmp
                left += 1
                right -= 1
        if left == right:
            if pos[order[right], ch] < sep:
                left += 1
            else:
                right -= 1
        if lo_i < right:
            stack[top, 0] = lo_i
            stack[top, 1] = right
            top += 1
        if left < hi_i:
            stack[top, 0] = left
            stack[top, 1] = hi_i
            top += 1


@numba.njit(cache=True)
def _weld_kernel(pos, nrm, uv, cells, n_cells):  # pragma: no cover - compiled
    """Representatives of every corner: mikktspace.c's GenerateSharedVerticesIndexList
    over precomputed grid cells (see `_weld_cells`, `_merge_cell`)."""
    n = pos.shape[0]
    rep = np.empty(n, np.int64)
    for c in range(n):
        rep[c] = (c // 3) * 4 + c % 3  # MakeIndex(f, k)
    count = np.zeros(n_cells + 1, np.int64)
    for c in range(n):
        count[cells[c] + 1] += 1
    for k in range(n_cells):
        count[k + 1] += count[k]
    table = np.empty(n, np.int64)
    fill = count[:n_cells].copy()
    for c in range(n):
        table[fill[cells[c]]] = c
        fill[cells[c]] += 1
    for k in range(n_cells):
        if count[k + 1] - count[k] >= 2:
            _merge_cell(pos, nrm, uv, table[count[k]:count[k + 1]], rep)
    return rep


def _weld_corners(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray) -> np.ndarray:
    """The weld id of every corner: mikktspace.c's representative, ``4*f + k`` of its
    chosen corner.

    Corners whose position, normal and UV are all exactly equal (float ``==``: ``-0.0``
    and ``0.0`` weld, a NaN welds with nothing) share an id. Which corner of such a set
    represents it is the reference's choice (the first in the order its hash grid and
    recursive split leave them in), reproduced exactly because the edge sort below, and
    hence which edges pair, depends on the id values.

    Parameters
    ----------
    positions : (C, 3) float32
    normals : (C, 3) float32
    uvs : (C, 2) float32

    Returns
    -------
    (C,) int64
        Weld id per corner.
    """
    cells = _weld_cells(positions)
    return _weld_kernel(np.ascontiguousarray(positions), np.ascontiguousarray(normals),
                        np.ascontiguousarray(uvs), cells, _WELD_CELLS)


def _degenerate_triangles(positions: np.ndarray) -> np.ndarray:
    """Triangles with two exactly coinciding corner positions.

    Parameters
    ----------
    positions : (F, 3, 3) float32

    Returns
    -------
    (F,) bool
    """
    p0, p1, p2 = positions[:, 0], positions[:, 1], positions[:, 2]
    return (p0 == p1).all(axis=1) | (p0 == p2).all(axis=1) | (p1 == p2).all(axis=1)


# --------------------------------------------------------------------------------------------
# Stage 3: per-triangle derivatives
# --------------------------------------------------------------------------------------------


def _triangle_derivatives(
    positions: np.ndarray, uvs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """First order derivatives of position with respect to u and v, per triangle.

    With edges ``d1 = p1 - p0``, ``d2 = p2 - p0`` and UV edges ``(s1, t1)``, ``(s2, t2)``,
    solving the 2x2 system gives ``dP/du ~ t2*d1 - t1*d2`` and ``dP/dv ~ -s2*d1 + s1*d2``,
    both up to the factor ``1 / (s1*t2 - t1*s2)`` (twice the signed UV area). The directions
    are normalised and flipped where the mapping is mirrored, so that they always point along
    +u and +v.

    Parameters
    ----------
    positions : (T, 3, 3) float32
    uvs : (T, 3, 2) float32

    Returns
    -------
    v_os : (T, 3) float32
        Unit direction of increasing u (zero where undefined).
    v_ot : (T, 3) float32
        Unit direction of increasing v (zero where undefined).
    orient : (T,) bool
        True where the UV mapping preserves orientation (signed UV area > 0).
    any_group : (T,) bool
        True where the derivatives are unusable (zero UV area or zero magnitude): such a
        triangle joins whatever group reaches it first and contributes no tangent.
    """
    d1 = positions[:, 1] - positions[:, 0]
    d2 = positions[:, 2] - positions[:, 0]
    s1 = uvs[:, 1, 0] - uvs[:, 0, 0]
    t1 = uvs[:, 1, 1] - uvs[:, 0, 1]
    s2 = uvs[:, 2, 0] - uvs[:, 0, 0]
    t2 = uvs[:, 2, 1] - uvs[:, 0, 1]

    signed_area_x2 = s1 * t2 - t1 * s2
    v_os = t2[:, None] * d1 - t1[:, None] * d2
    v_ot = (-s2)[:, None] * d1 + s1[:, None] * d2

    orient = signed_area_x2 > 0
    has_area = np.abs(signed_area_x2) > _FLT_MIN
    abs_area = np.abs(signed_area_x2)
    len_os = np.sqrt(_dot(v_os, v_os))
    len_ot = np.sqrt(_dot(v_ot, v_ot))
    flip = np.where(orient, _F32(1.0), _F32(-1.0))

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        scale_os = flip / len_os
        scale_ot = flip / len_ot
        mag_s = len_os / abs_area
        mag_t = len_ot / abs_area
        unit_os = scale_os[:, None] * v_os
        unit_ot = scale_ot[:, None] * v_ot
    zero = np.zeros_like(v_os)
    v_os = np.where((has_area & (len_os > _FLT_MIN))[:, None], unit_os, zero)
    v_ot = np.where((has_area & (len_ot > _FLT_MIN))[:, None], unit_ot, zero)

    healthy = has_area & (mag_s > _FLT_MIN) & (mag_t > _FLT_MIN)
    return v_os, v_ot, orient, ~healthy


def _corner_angles(positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Angle of each triangle at each corner, measured in the plane of the corner normal.

    Both edges leaving the corner are projected into the normal's plane and normalised; the
    angle between them weights the triangle's contribution to the vertex tangent.

    Parameters
    ----------
    positions : (T, 3, 3) float32
    normals : (T, 3, 3) float32

    Returns
    -------
    (T, 3) float32
        Angle in radians.
    """
    prev_p = np.roll(positions, 1, axis=1)
    next_p = np.roll(positions, -1, axis=1)
    to_prev = _normalize_nonzero(_project_to_plane(prev_p - positions, normals))
    to_next = _normalize_nonzero(_project_to_plane(next_p - positions, normals))
    cos = np.clip(_dot(to_prev, to_next), _F32(-1.0), _F32(1.0))
    # The reference evaluates acos in double and rounds the angle to float.
    return np.arccos(cos.astype(np.float64)).astype(np.float32)


# --------------------------------------------------------------------------------------------
# Stage 4: edge adjacency
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _quicksort_edges(edges, left, right, channel, seed):  # pragma: no cover - compiled
    """mikktspace.c's QuickSortEdges: sort rows ``left..right`` of `edges` (i0, i1, f)
    by column `channel`, with its pivot rule (a rotate-and-add pseudo-random index) and
    its swaps, so equal keys end in the same (unstable) order as in the C code.

    Each call's updated seed goes to both of its sub-ranges, which are disjoint, so an
    explicit stack in any order reproduces the recursion.
    """
    if right - left < 1:
        return
    mask = np.int64(0xFFFFFFFF)
    stack = np.empty((2 * (right - left + 2) + 2, 3), np.int64)
    stack[0, 0] = left
    stack[0, 1] = right
    stack[0, 2] = seed
    top = 1
    while top > 0:
        top -= 1
        lo_i = stack[top, 0]
        hi_i = stack[top, 1]
        s = stack[top, 2]
        n = hi_i - lo_i + 1
        if n < 2:
            continue
        if n == 2:
            if edges[lo_i, channel] > edges[hi_i, channel]:
                for c in range(3):
                    tmp = edges[lo_i, c]
                    edges[lo_i, c] = edges[hi_i, c]
                    edges[hi_i, c] = tmp
            continue
        t = s & 31
        if t != 0:  # a 32-bit rotate left by t (by 0: the seed itself)
            t = ((s << t) | (s >> (32 - t))) & mask
        else:
            t = s
        s = (s + t + 3) & mask
        i_l = lo_i
        i_r = hi_i
        mid = edges[lo_i + s % n, channel]
        while True:
            while edges[i_l, channel] < mid:
                i_l += 1
            while edges[i_r, channel] > mid:
                i_r -= 1
            if i_l <= i_r:
                for c in range(3):
                    tmp = edges[i_l, c]
                    edges[i_l, c] = edges[i_r, c]
                    edges[i_r, c] = tmp
                i_l += 1
                i_r -= 1
            if not i_l <= i_r:
                break
        if lo_i < i_r:
            stack[top, 0] = lo_i
            stack[top, 1] = i_r
            stack[top, 2] = s
            top += 1
        if i_l < hi_i:
            stack[top, 0] = i_l
            stack[top, 1] = hi_i
            stack[top, 2] = s
            top += 1


@numba.njit(cache=True)
def _edge_of(ids, a, b):  # pragma: no cover - compiled
    """mikktspace.c's GetEdge: (start id, end id, edge number) of the triangle edge with
    the ids {a, b}; edge e runs from corner e to corner e + 1."""
    if ids[0] == a or ids[0] == b:
        if ids[1] == a or ids[1] == b:
            return ids[0], ids[1], 0
        return ids[2], ids[0], 2
    return ids[1], ids[2], 1


@numba.njit(cache=True)
def _sort_edges_like_the_reference(edges, seed):  # pragma: no cover - compiled
    """mikktspace.c's BuildNeighborsFast edge sort, in place on rows (min id, max id, f).

    Edges are quicksorted by the smaller id; each run of equal smaller ids is then sorted
    by the larger id *when the next run starts*, so the last run is never sorted
    (likewise the sort by triangle within equal id pairs).
    """
    n_edges = edges.shape[0]
    _quicksort_edges(edges, 0, n_edges - 1, 0, seed)
    start = 0
    for i in range(1, n_edges):
        if edges[start, 0] != edges[i, 0]:
            _quicksort_edges(edges, start, i - 1, 1, seed)
            start = i
    start = 0
    for i in range(1, n_edges):
        if edges[start, 0] != edges[i, 0] or edges[start, 1] != edges[i, 1]:
            _quicksort_edges(edges, start, i - 1, 2, seed)
            start = i


@numba.njit(cache=True)
def _pair_edges(edges, vertex_ids):  # pragma: no cover - compiled
    """mikktspace.c's BuildNeighborsFast pairing over sorted rows (min id, max id, f).

    Walking the list, an edge not yet paired looks for its twin (same ids, the other
    direction, not yet paired) only among the *directly following* entries with the same
    id pair; after the reference's sort, a twin separated from it by another pair (in the
    unsorted last run) is not found and both edges stay borders there. After a full sort
    every twin is found.
    """
    n_tris = vertex_ids.shape[0]
    n_edges = edges.shape[0]
    neighbors = np.full((n_tris, 3), -1, dtype=np.int64)
    for i in range(n_edges):
        i0 = edges[i, 0]
        i1 = edges[i, 1]
        f = edges[i, 2]
        a0, a1, ea = _edge_of(vertex_ids[f], i0, i1)
        if neighbors[f, ea] != -1:
            continue
        j = i + 1
        while j < n_edges and edges[j, 0] == i0 and edges[j, 1] == i1:
            t = edges[j, 2]
            b1, b0, eb = _edge_of(vertex_ids[t], i0, i1)  # B read backwards
            if a0 == b0 and a1 == b1 and neighbors[t, eb] == -1:
                neighbors[f, ea] = t
                neighbors[t, eb] = f
                break
            j += 1
    return neighbors


def _edge_neighbors(vertex_ids: np.ndarray, basis: str = "mikktspace") -> np.ndarray:
    """Triangle across each edge, where edge ``e`` runs from corner ``e`` to corner ``e+1``.

    Parameters
    ----------
    vertex_ids : (T, 3) int64
        Weld ids of the corners (mikktspace.c's representatives, `_weld_corners`).
    basis : "mikktspace": paired exactly as mikktspace.c's BuildNeighborsFast pairs them
        (`_sort_edges_like_the_reference`, `_pair_edges`); "mikktspace-blender": edges
        fully sorted by (min id, max id, triangle), so every edge with a free twin pairs
        (the lowest-numbered free triangles first where more than two share it), as
        Blender's MikkTSpace pairs them.

    Returns
    -------
    (T, 3) int64
        Neighbouring triangle index, or -1 on a border (or an edge left unpaired).
    """
    ids = np.ascontiguousarray(vertex_ids, np.int64)
    start = ids.reshape(-1)
    end = np.roll(ids, -1, axis=1).reshape(-1)
    edges = np.stack([np.minimum(start, end), np.maximum(start, end),
                      np.repeat(np.arange(ids.shape[0], dtype=np.int64), 3)], axis=1)
    if basis == "mikktspace":
        _sort_edges_like_the_reference(edges, _SORT_SEED)
    elif basis == "mikktspace-blender":
        edges = edges[np.lexsort((edges[:, 2], edges[:, 1], edges[:, 0]))]
    else:
        raise ValueError(f"basis must be one of {TANGENT_BASES}, got {basis!r}")
    return _pair_edges(np.ascontiguousarray(edges), ids)


# --------------------------------------------------------------------------------------------
# Stage 5: vertex groups (Build4RuleGroups)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _build_vertex_groups(vertex_ids, neighbors, orient, any_group):  # pragma: no cover
    """Group the triangles around each vertex that are connected with the same orientation.

    Triangles are visited in order, corners 0..2; an unassigned corner of a healthy triangle
    seeds a group at its vertex, which then spreads depth first (the edge leaving the corner,
    then the edge arriving at it) to neighbours that share the vertex and the orientation.
    A "group with anything" triangle adopts the orientation of the first group that reaches
    it at any of its corners (the reference's one order dependency). ``orient`` is updated
    in place for those triangles.

    Returns
    -------
    corner_group : (T, 3) int64, group of each corner or -1
    group_start, group_size : (G,) int64, slice of ``group_corners`` per group
    group_corners : (3T,) int64, flat corner indices ``3*t + k`` of the group members
    group_orient : (G,) bool
    """
    n_tris = vertex_ids.shape[0]
    corner_group = np.full((n_tris, 3), -1, dtype=np.int64)
    group_start = np.zeros(3 * n_tris, dtype=np.int64)
    group_size = np.zeros(3 * n_tris, dtype=np.int64)
    group_orient = np.zeros(3 * n_tris, dtype=np.bool_)
    group_corners = np.zeros(3 * n_tris, dtype=np.int64)
    # Each visited triangle pushes at most two neighbours.
    stack = np.zeros(2 * n_tris + 2, dtype=np.int64)
    n_groups = 0
    offset = 0
    for f in range(n_tris):
        for i in range(3):
            if any_group[f] or corner_group[f, i] != -1:
                continue
            g = n_groups
            n_groups += 1
            vertex = vertex_ids[f, i]
            group_orient[g] = orient[f]
            group_start[g] = offset
            size = 0
            top = 0
            stack[top] = f
            top += 1
            while top > 0:
                top -= 1
                t = stack[top]
                k = 0
                while vertex_ids[t, k] != vertex:
                    k += 1
                if corner_group[t, k] != -1:
                    continue  # already in this group, or claimed by another one
                if any_group[t]:
                    untouched = (
                        corner_group[t, 0] == -1
                        and corner_group[t, 1] == -1
                        and corner_group[t, 2] == -1
                    )
                    if untouched:
                        orient[t] = group_orient[g]
                if orient[t] != group_orient[g]:
                    continue
                corner_group[t, k] = g
                group_corners[offset + size] = 3 * t + k
                size += 1
                # Push the arriving edge first so that the leaving edge is walked first.
                right = neighbors[t, (k + 2) % 3]
                left = neighbors[t, k]
                if right >= 0:
                    stack[top] = right
                    top += 1
                if left >= 0:
                    stack[top] = left
                    top += 1
            group_size[g] = size
            offset += size
    return (
        corner_group,
        group_start[:n_groups],
        group_size[:n_groups],
        group_corners,
        group_orient[:n_groups],
    )


# --------------------------------------------------------------------------------------------
# Stage 6: sub-groups and accumulated tangents (GenerateTSpaces / EvalTspace)
# --------------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _accumulate_group_tangents(
    group_start, group_size, group_corners, proj_os, proj_ot, angles, any_group, threshold,
    out
):  # pragma: no cover - compiled
    """Angle-weighted mean of the projected u-directions, per sub-group of each group.

    For every member triangle ``f`` of a group, its sub-group is the set of members ``t``
    with ``cos(vOs_f, vOs_t) > threshold`` and ``cos(vOt_f, vOt_t) > threshold`` (or either
    is a "group with anything" triangle, or ``t == f``). The tangent written to ``f``'s
    corner is the normalised sum, over the healthy members of that sub-group in triangle
    order, of angle * projected unit vOs. Identical sub-groups are evaluated once.

    Parameters
    ----------
    proj_os, proj_ot : (3T, 3) float32, derivatives projected to each corner's normal plane
    angles : (3T,) float32, corner angles
    any_group : (T,) bool
    out : (3T, 3) float32, zeros
        Filled with the tangent per flat corner; rows of corners in no group stay zero.

    Only element-wise loops and 1-D allocations, no numpy sort or array expression: those
    would each compile a numba implementation of their own (measured: the argsort, the
    ``//`` and the row copies took 2.5-4 s of this kernel's 4-7.6 s first compile).
    """
    zero = np.float32(0.0)
    one = np.float32(1.0)
    flt_min = np.float32(1.1754943508222875e-38)
    for g in range(group_start.shape[0]):
        m = group_size[g]
        # Sub-group members are summed in increasing triangle order, as the reference sorts.
        # A group holds one corner per (healthy) triangle, so sorting the corner indices
        # sorts the triangles, and the order of equal keys cannot arise (insertion sort).
        members = group_corners[group_start[g] : group_start[g] + m].copy()
        for a in range(1, m):
            ca = members[a]
            b = a - 1
            while b >= 0 and members[b] // 3 > ca // 3:
                members[b + 1] = members[b]
                b -= 1
            members[b + 1] = ca
        masks = np.zeros(m * m, dtype=np.bool_)  # row u: the members of sub-group u
        tangents = np.zeros(m * 3, dtype=np.float32)
        mask = np.zeros(m, dtype=np.bool_)
        n_unique = 0
        for a in range(m):
            ca = members[a]
            for b in range(m):
                cb = members[b]
                cos_s = (
                    proj_os[ca, 0] * proj_os[cb, 0]
                    + proj_os[ca, 1] * proj_os[cb, 1]
                    + proj_os[ca, 2] * proj_os[cb, 2]
                )
                cos_t = (
                    proj_ot[ca, 0] * proj_ot[cb, 0]
                    + proj_ot[ca, 1] * proj_ot[cb, 1]
                    + proj_ot[ca, 2] * proj_ot[cb, 2]
                )
                mask[b] = (
                    any_group[ca // 3]
                    or any_group[cb // 3]
                    or ca == cb
                    or (cos_s > threshold and cos_t > threshold)
                )
            # Reuse an identical sub-group if one was already evaluated.
            found = -1
            for u in range(n_unique):
                same = True
                for b in range(m):
                    if masks[u * m + b] != mask[b]:
                        same = False
                        break
                if same:
                    found = u
                    break
            if found == -1:
                sx = zero
                sy = zero
                sz = zero
                for b in range(m):
                    cb = members[b]
                    if not mask[b] or any_group[cb // 3]:
                        continue
                    w = angles[cb]
                    sx = sx + w * proj_os[cb, 0]
                    sy = sy + w * proj_os[cb, 1]
                    sz = sz + w * proj_os[cb, 2]
                if abs(sx) > flt_min or abs(sy) > flt_min or abs(sz) > flt_min:
                    inv_len = one / np.sqrt(sx * sx + sy * sy + sz * sz)
                    sx = sx * inv_len
                    sy = sy * inv_len
                    sz = sz * inv_len
                found = n_unique
                for b in range(m):
                    masks[found * m + b] = mask[b]
                tangents[found * 3] = sx
                tangents[found * 3 + 1] = sy
                tangents[found * 3 + 2] = sz
                n_unique += 1
            for i in range(3):
                out[ca, i] = tangents[found * 3 + i]
    return out


# --------------------------------------------------------------------------------------------
# Stage 7: degenerate triangles (DegenEpilogue)
# --------------------------------------------------------------------------------------------


def _copy_to_degenerate(
    weld_ids: np.ndarray, degenerate: np.ndarray, tangents: np.ndarray, signs: np.ndarray
) -> None:
    """Give each corner of a degenerate triangle the frame of the first healthy welded corner.

    "First" is in corner order ``3*f + k`` over non-degenerate triangles. Corners with no such
    partner keep the default frame. Works in place.

    Parameters
    ----------
    weld_ids : (F, 3) int64
    degenerate : (F,) bool
    tangents : (F, 3, 3) float32, modified in place
    signs : (F, 3) float32, modified in place
    """
    if not degenerate.any():
        return
    good_ids = weld_ids[~degenerate].reshape(-1)
    good_flat = np.flatnonzero(np.repeat(~degenerate, 3))
    unique_ids, first = np.unique(good_ids, return_index=True)
    source = good_flat[first]

    dst_flat = np.flatnonzero(np.repeat(degenerate, 3))
    dst_ids = weld_ids.reshape(-1)[dst_flat]
    pos = np.minimum(np.searchsorted(unique_ids, dst_ids), max(unique_ids.shape[0] - 1, 0))
    hit = unique_ids.shape[0] > 0
    matched = (unique_ids[pos] == dst_ids) if hit else np.zeros(dst_ids.shape, dtype=bool)

    flat_t = tangents.reshape(-1, 3)
    flat_s = signs.reshape(-1)
    flat_t[dst_flat[matched]] = flat_t[source[pos[matched]]]
    flat_s[dst_flat[matched]] = flat_s[source[pos[matched]]]


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def _check_corner_array(name: str, array: np.ndarray, width: int) -> np.ndarray:
    """Validate a per-corner array of shape (F, 3, width) and return it as float32."""
    array = np.asarray(array)
    if array.ndim != 3 or array.shape[1] != 3 or array.shape[2] != width:
        raise ValueError(f"{name} must have shape (F, 3, {width}), got {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float32)


def corner_tangents(
    positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray, *,
    basis: str = "mikktspace",
) -> tuple[np.ndarray, np.ndarray]:
    """MikkTSpace tangent and bitangent sign for every face corner.

    Parameters
    ----------
    positions : (F, 3, 3) float
        Object-space position of corner ``k`` of triangle ``f``.
    normals : (F, 3, 3) float
        Corner normals, unit length (as MikkTSpace expects).
    uvs : (F, 3, 2) float
        Corner texture coordinates.
    basis : "mikktspace" (default): bit for bit mikktspace.c, as Unity, Unreal, Godot and
        most tools compute it. "mikktspace-blender": the same but with every twin edge
        paired (see `_edge_neighbors`), as Blender's own MikkTSpace (``Mesh.calc_tangents``,
        tested with Blender 5.0.1) pairs them; the two differ only where mikktspace.c's
        edge sort leaves a twin unpaired.

    Returns
    -------
    tangents : (F, 3, 3) float32
        Unit tangent per corner, in the corner normal's plane, pointing along +u; (0, 0, 0)
        where the u-direction is parallel to the normal, as the reference writes.
    signs : (F, 3) float32
        +1 or -1 per corner, so that ``bitangent = sign * cross(normal, tangent)``.

    Notes
    -----
    Inputs are converted to float32 and processed with the reference's float32 arithmetic.
    Output is per corner, in input order; see the module docstring for the contract. As in
    the reference, a corner that no group reaches (a triangle with unusable UVs that only
    borders the other orientation, or a degenerate triangle with no healthy welded corner)
    keeps the initial frame: tangent +X, sign -1.

    Examples
    --------
    >>> p = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]]])
    >>> n = np.broadcast_to([0.0, 0.0, 1.0], p.shape)
    >>> t, s = corner_tangents(p, n, p[..., :2])
    >>> t[0, 0].tolist(), s[0].tolist()
    ([1.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    """
    positions = _check_corner_array("positions", positions, 3)
    normals = _check_corner_array("normals", normals, 3)
    uvs = _check_corner_array("uvs", uvs, 2)
    n_faces = positions.shape[0]
    if normals.shape[0] != n_faces or uvs.shape[0] != n_faces:
        raise ValueError(
            f"positions, normals and uvs must have the same F, got "
            f"{positions.shape[0]}, {normals.shape[0]}, {uvs.shape[0]}"
        )

    tangents = np.tile(_DEFAULT_TANGENT, (n_faces, 3, 1))
    signs = np.full((n_faces, 3), _DEFAULT_SIGN, dtype=np.float32)
    if n_faces == 0:
        return tangents, signs

    weld_ids = _weld_corners(
        positions.reshape(-1, 3), normals.reshape(-1, 3), uvs.reshape(-1, 2)
    ).reshape(n_faces, 3)
    degenerate = _degenerate_triangles(positions)
    healthy = np.flatnonzero(~degenerate)

    # Everything below works on the non-degenerate triangles, kept in their input order.
    pos = positions[healthy]
    nrm = normals[healthy]
    vid = weld_ids[healthy]
    v_os, v_ot, orient, any_group = _triangle_derivatives(pos, uvs[healthy])
    if basis not in TANGENT_BASES:
        raise ValueError(f"basis must be one of {TANGENT_BASES}, got {basis!r}")
    neighbors = _edge_neighbors(vid, basis)
    corner_group, group_start, group_size, group_corners, group_orient = _build_vertex_groups(
        vid, neighbors, orient, any_group
    )

    # Derivatives seen from each corner: projected into the corner normal's plane.
    proj_os = _normalize_nonzero(_project_to_plane(v_os[:, None, :], nrm)).reshape(-1, 3)
    proj_ot = _normalize_nonzero(_project_to_plane(v_ot[:, None, :], nrm)).reshape(-1, 3)
    angles = _corner_angles(pos, nrm).reshape(-1)
    group_tangents = _accumulate_group_tangents(
        group_start,
        group_size,
        group_corners,
        np.ascontiguousarray(proj_os),
        np.ascontiguousarray(proj_ot),
        angles,
        any_group,
        _THRESHOLD_COS,
        np.zeros((proj_os.shape[0], 3), np.float32),
    ).reshape(-1, 3, 3)

    # Corners no group reached (only "group with anything" triangles) keep the default frame.
    assigned = corner_group >= 0
    healthy_t = tangents[healthy]
    healthy_s = signs[healthy]
    healthy_t[assigned] = group_tangents[assigned]
    healthy_s[assigned] = np.where(group_orient[corner_group[assigned]], _F32(1.0), _F32(-1.0))
    tangents[healthy] = healthy_t
    signs[healthy] = healthy_s

    _copy_to_degenerate(weld_ids, degenerate, tangents, signs)
    return tangents, signs
