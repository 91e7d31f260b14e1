"""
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
  that says whether the UV mapping keeps or flips orientation there.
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
decisions (welds, orientation, degeneracy, grouping) come out the same:

1. weld corners whose position, normal and UV are all exactly equal (float ``==``);
2. mark triangles with two coinciding positions as degenerate and set them aside;
3. per remaining triangle, the normalised first order derivatives ``vOs`` (d position / d u)
   and ``vOt`` (d position / d v), the orientation flag (signed UV area > 0) and the
   "group with anything" flag for triangles whose UV derivatives are unusable;
4. pair triangles across shared (welded) edges;
5. around every vertex, group the triangles reachable across shared edges with the same UV
   orientation (the reference's ``Build4RuleGroups``);
6. per group, split into sub-groups by comparing projected ``vOs``/``vOt`` directions against
   the reference's threshold, accumulate the tangent projected into the normal's plane
   (``T - (N.T) N``), weighted by the corner angle, and normalise it;
7. degenerate triangles copy the frame of the first healthy corner welded to theirs
   (``DegenEpilogue``).

Only triangles are supported, so the reference's quad handling (split diagonal, forced
shared orientation, one-degenerate-triangle quads) never applies. The sequential parts (edge
pairing, group walking, sub-grouping) are numba kernels; everything else is numpy.

Known difference: the reference's edge sort leaves its last bucket (the edges whose smaller
welded vertex id is the largest) unsorted by the second vertex, which can leave one of those
edges unpaired there. Reproducing that would need the reference's exact weld ids and seeded
quicksort; here every edge is paired with its twin.
"""

from __future__ import annotations

import numpy as np

from ._numba import numba_module

numba = numba_module()

__all__ = ["corner_tangents", "mesh_tangents"]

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


def _weld_corners(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray) -> np.ndarray:
    """Give equal ids to corners whose position, normal and UV are all exactly equal.

    Equality is float ``==`` as in the reference, so ``-0.0`` and ``0.0`` weld and a corner
    with a NaN welds with nothing. The ids are arbitrary labels; only which corners share one
    matters.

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
    # Adding +0.0 turns -0.0 into +0.0, after which float equality is byte equality.
    values = np.ascontiguousarray(np.concatenate([positions, normals, uvs], axis=1) + _F32(0.0))
    rows = values.view(np.dtype((np.void, values.shape[1] * values.itemsize))).ravel()
    _, ids = np.unique(rows, return_inverse=True)
    ids = ids.reshape(-1).astype(np.int64)
    # NaN != NaN: such corners stay on their own, whatever their bytes.
    lonely = np.flatnonzero(np.isnan(values).any(axis=1))
    ids[lonely] = ids.shape[0] + np.arange(lonely.shape[0])
    return ids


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
def _pair_sorted_edges(order, lo, hi, start, n_tris):  # pragma: no cover - compiled
    """Pair half-edges in (lo, hi, triangle) order, greedily like the reference.

    A half-edge is matched with the first later one on the same vertex pair that runs the
    other way and is still free. On a manifold mesh that is simply its twin; where more than
    two triangles share an edge, the lowest-numbered free ones pair first.
    """
    neighbors = np.full((n_tris, 3), -1, dtype=np.int64)
    n_half = order.shape[0]
    for a in range(n_half):
        ha = order[a]
        ta, ea = ha // 3, ha % 3
        if neighbors[ta, ea] != -1:
            continue
        b = a + 1
        while b < n_half:
            hb = order[b]
            if lo[hb] != lo[ha] or hi[hb] != hi[ha]:
                break
            tb, eb = hb // 3, hb % 3
            if start[hb] != start[ha] and neighbors[tb, eb] == -1:
                neighbors[ta, ea] = tb
                neighbors[tb, eb] = ta
                break
            b += 1
    return neighbors


def _edge_neighbors(vertex_ids: np.ndarray) -> np.ndarray:
    """Triangle across each edge, where edge ``e`` runs from corner ``e`` to corner ``e+1``.

    Parameters
    ----------
    vertex_ids : (T, 3) int64
        Weld ids of the corners.

    Returns
    -------
    (T, 3) int64
        Neighbouring triangle index, or -1 on a border (or an unpaired non-manifold edge).
    """
    start = vertex_ids.reshape(-1)
    end = np.roll(vertex_ids, -1, axis=1).reshape(-1)
    lo = np.minimum(start, end)
    hi = np.maximum(start, end)
    half_edge = np.arange(start.shape[0], dtype=np.int64)
    order = np.lexsort((half_edge, hi, lo))  # triangle order is half-edge order
    return _pair_sorted_edges(order, lo, hi, start, vertex_ids.shape[0])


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
    positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray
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

    Returns
    -------
    tangents : (F, 3, 3) float32
        Unit tangent per corner, in the corner normal's plane, pointing along +u.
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
    neighbors = _edge_neighbors(vid)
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


def mesh_tangents(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, uvs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """MikkTSpace tangents for an indexed mesh, returned per face corner.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
        Vertex indices of each triangle.
    normals : (V, 3) float
        Unit vertex normals.
    uvs : (V, 2) float
        Vertex texture coordinates.

    Returns
    -------
    tangents : (F, 3, 3) float32
    signs : (F, 3) float32
        As :func:`corner_tangents`, for corner ``k`` of face ``f``.
    """
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (F, 3), got {faces.shape}")
    return corner_tangents(
        np.asarray(vertices)[faces], np.asarray(normals)[faces], np.asarray(uvs)[faces]
    )
