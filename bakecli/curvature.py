"""curvature.py: the high-poly's signed mean curvature at its vertices, and the range a
curvature map stores.

The estimate is the cotangent Laplacian over the mixed Voronoi areas (Meyer, Desbrun,
Schroeder and Barr 2003, "Discrete differential-geometry operators for triangulated
2-manifolds"): at vertex i,

    K_i = 1 / (2 A_i) * sum over edges ij of (cot a_ij + cot b_ij) (p_i - p_j)

is the mean curvature normal 2 H n, a_ij and b_ij the angles opposite edge ij, A_i the
vertex's mixed area (Voronoi inside non-obtuse triangles, a half or a quarter of an
obtuse one's). H = (K_i . n_i) / 2 with n_i the area-weighted normal of the faces
around i (counter-clockwise faces: outward), so H = (k1 + k2) / 2 is positive where the
surface is convex and 1/r on a sphere of radius r. Per vertex rather than by rays: one
pass over the faces (numpy, no loop over vertices; about a second for 1.3 M triangles),
no rays per sample, and exact for the mesh the rays hit; a hit's value is its triangle's
three vertex values interpolated (hitattrs.py).

The mesh is welded by position first (vertices split at UV seams or hard normals are one
point of the surface, so the estimate sees no false boundary there), and faces of zero
area are left out. On an open mesh's boundary the Laplacian sees half a fan, so a
boundary vertex takes the mean of its interior neighbours' values (0 where it has none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._numba import device, njit
from .normals import weld_positions

#: Passes that give boundary vertices their neighbours' values (a strip this many faces
#: wide along an open edge with every corner on it still gets values).
BOUNDARY_PASSES = 8


def weld(positions: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(faces over the welded vertices (F, 3), vertex -> welded index (V,)): vertices at
    exactly the same position (-0.0 = 0.0) become one, numbered in the order of their
    first vertex (`normals.weld_positions`)."""
    inverse = weld_positions(positions)
    return inverse[np.asarray(faces, np.int64)], inverse


@dataclass(frozen=True)
class MeanCurvature:
    """A mesh's mean curvature estimate (`mean_curvature`).

    vertex : (V,) float64 H at every vertex of the mesh (1/object units; 0 at a vertex
        no face with area uses).
    welded, area : (U,) float64 H and mixed area (object units^2) of each welded
        vertex: the areas sum to the surface's area, the weights of `curvature_range`.
    """

    vertex: np.ndarray
    welded: np.ndarray
    area: np.ndarray
    points: np.ndarray | None = None  # (U, 3) the welded vertices' positions
    inverse: np.ndarray | None = None  # (V,) vertex -> welded index


def mean_curvature(positions: np.ndarray, faces: np.ndarray) -> MeanCurvature:
    """The signed mean curvature of the mesh (V, 3) positions, (F, 3) counter-clockwise
    faces at its vertices: the cotangent estimate of the module docstring on the mesh
    welded by position (compiled: one pass over the faces)."""
    p = np.ascontiguousarray(positions, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    welded, inverse = weld(p, f)
    n = int(inverse.max()) + 1 if len(inverse) else 0
    h = np.zeros(n)
    area = np.zeros(n)
    where = np.zeros((n, 3))
    where[inverse] = p  # the welded vertices' positions
    _curvature_kernel(where, welded, np.zeros((n, 3)), np.zeros((n, 3)), area,
                      np.zeros(n, np.uint64), h)
    return MeanCurvature(h[inverse], h, area, where, inverse)


#: The most vertex pairs a --curvature-radius average may visit: about 12 s at the 8 ns a
#: pair measured on the 1.3M-triangle bench high-poly (322M pairs at radius 0.03, 2.6 s,
#: one thread); a radius that takes in much of a dense mesh is refused rather than run
#: for hours.
MAX_RADIUS_PAIRS = 1_500_000_000


def smoothed(curvature: MeanCurvature, radius: float) -> MeanCurvature:
    """`curvature` averaged over a ball: at each welded vertex, the mean of H over the
    welded vertices within Euclidean distance `radius` (object units) of it, each
    weighted by its mixed area, so the result is the mean curvature of the surface
    within the ball (a sphere's 1/r stays 1/r). The scale of --curvature-radius: a scan's
    vertex-scale noise (whose H grows as the inverse square of its edge length) averages
    out, the shape's curvature stays. A ball, not a geodesic disc: parts closer than
    `radius` across empty space (the two sides of a thin plate) are averaged together.
    `InputError` when the ball holds so many vertices that the pairs exceed
    `MAX_RADIUS_PAIRS`."""
    from .errors import InputError

    p, h, area = curvature.points, curvature.welded, curvature.area
    if p is None or curvature.inverse is None or len(p) == 0 or radius <= 0:
        return curvature
    lo = p.min(axis=0)
    with np.errstate(over="ignore"):
        cells_per_axis = np.floor((p.max(axis=0) - lo) / radius) + 3
        cells = float(np.prod(cells_per_axis))
    if not cells < 2.0 ** 62:
        raise InputError(f"--curvature-radius {radius:g} is too small for the high-poly's "
                         "extent (more cells than a 64-bit key numbers)")
    cell = np.floor((p - lo) / radius).astype(np.int64)
    dims = cell.max(axis=0) + 3  # a margin cell either side: neighbours never wrap
    cell += 1
    key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    cells, counts = np.unique(sorted_key, return_counts=True)
    pairs = _neighbour_pairs(cells, counts, dims)
    if pairs > MAX_RADIUS_PAIRS:
        raise InputError(f"--curvature-radius {radius:g} takes in too much of the "
                         f"high-poly ({pairs:.3g} vertex pairs to average, at most "
                         f"{MAX_RADIUS_PAIRS:.3g}); give a smaller radius")
    out = np.empty_like(h)
    _ball_mean_kernel(p[order], h[order], area[order], sorted_key, dims, radius * radius,
                      out)
    welded = np.empty_like(h)
    welded[order] = out
    return MeanCurvature(welded[curvature.inverse], welded, area, p, curvature.inverse)


def _neighbour_pairs(cells: np.ndarray, counts: np.ndarray, dims: np.ndarray) -> float:
    """How many (vertex, vertex in one of its 27 neighbour cells) pairs the ball average
    visits: the sum over occupied cells of its count times its neighbourhood's."""
    total = 0.0
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                other = cells + (dx * dims[1] + dy) * dims[2] + dz
                at = np.searchsorted(cells, other)
                at = np.minimum(at, len(cells) - 1)
                hit = cells[at] == other
                total += float(np.dot(counts[hit].astype(np.float64),
                                      counts[at[hit]].astype(np.float64)))
    return total


@njit(cache=True, nogil=True)
def _ball_mean_kernel(p, h, area, key, dims, r2, out):  # pragma: no cover
    """out[i] = sum(area[j] h[j]) / sum(area[j]) over j with |p_j - p_i|^2 <= r2; the
    points sorted by their cell `key` (cells of the radius, `dims` per axis)."""
    n = p.shape[0]
    for i in range(n):
        k = key[i]
        num = 0.0
        den = 0.0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    other = k + (dx * dims[1] + dy) * dims[2] + dz
                    j = np.searchsorted(key, other)
                    while j < n and key[j] == other:
                        d0 = p[j, 0] - p[i, 0]
                        d1 = p[j, 1] - p[i, 1]
                        d2 = p[j, 2] - p[i, 2]
                        if d0 * d0 + d1 * d1 + d2 * d2 <= r2:
                            num += area[j] * h[j]
                            den += area[j]
                        j += 1
        out[i] = num / den if den > 0.0 else h[i]


def vertex_mean_curvature(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V,) float64 signed mean curvature H (1/object units) at every vertex
    (`mean_curvature`'s `vertex`)."""
    return mean_curvature(positions, faces).vertex


@njit(cache=True, nogil=True)
def _curvature_kernel(p, f, lap, normal, area, signature, h):  # pragma: no cover
    """Sum the cotangent Laplacian, the mixed areas and the area-weighted normals over
    the faces with area; H per vertex; then each boundary vertex (its half-edges do not
    pair up: `signature` nonzero) from its interior neighbours."""
    n = p.shape[0]
    for t in range(f.shape[0]):
        i0, i1, i2 = f[t, 0], f[t, 1], f[t, 2]
        if i0 == i1 or i1 == i2 or i0 == i2:
            continue
        ax, ay, az = p[i1, 0] - p[i0, 0], p[i1, 1] - p[i0, 1], p[i1, 2] - p[i0, 2]
        bx, by, bz = p[i2, 0] - p[i0, 0], p[i2, 1] - p[i0, 1], p[i2, 2] - p[i0, 2]
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        dbl = math.sqrt(cx * cx + cy * cy + cz * cz)  # twice the area
        if dbl == 0.0:
            continue
        c0, s0 = _corner(p, i0, i1, i2, dbl)
        c1, s1 = _corner(p, i1, i2, i0, dbl)
        c2, s2 = _corner(p, i2, i0, i1, dbl)
        obtuse = c0 < 0.0 or c1 < 0.0 or c2 < 0.0
        _add_corner(p, lap, normal, area, signature, i0, i1, i2, c0, c1, s1, c2, s2,
                    obtuse, dbl, cx, cy, cz)
        _add_corner(p, lap, normal, area, signature, i1, i2, i0, c1, c2, s2, c0, s0,
                    obtuse, dbl, cx, cy, cz)
        _add_corner(p, lap, normal, area, signature, i2, i0, i1, c2, c0, s0, c1, s1,
                    obtuse, dbl, cx, cy, cz)
    for v in range(n):
        nl = math.sqrt(normal[v, 0] ** 2 + normal[v, 1] ** 2 + normal[v, 2] ** 2)
        if area[v] > 0.0 and nl > 0.0:
            h[v] = 0.25 * (lap[v, 0] * normal[v, 0] + lap[v, 1] * normal[v, 1]
                           + lap[v, 2] * normal[v, 2]) / (area[v] * nl)
    # boundary vertices from their known neighbours (interior ones first, then those
    # filled in a pass before: a strip of faces along the boundary can have every
    # corner on it), a few passes at most
    known = np.empty(n, np.bool_)
    open_vertices = 0
    for v in range(n):
        known[v] = signature[v] == 0
        open_vertices += not known[v]
    if open_vertices == 0:  # a closed mesh
        return
    total = np.zeros(n)
    count = np.zeros(n)
    for _ in range(BOUNDARY_PASSES):
        total[:] = 0.0
        count[:] = 0.0
        for t in range(f.shape[0]):
            for k in range(3):
                a, b = f[t, k], f[t, (k + 1) % 3]
                if known[b] and not known[a]:
                    total[a] += h[b]
                    count[a] += 1.0
                if known[a] and not known[b]:
                    total[b] += h[a]
                    count[b] += 1.0
        filled = 0
        for v in range(n):
            if not known[v] and count[v] > 0.0:
                h[v] = total[v] / count[v]
                known[v] = True
                filled += 1
        if filled == 0:
            break
    for v in range(n):
        if not known[v]:
            h[v] = 0.0


@device
def _corner(p, a, b, c, dbl):  # pragma: no cover
    """(cot of the angle at corner a of triangle a, b, c; the squared length of the edge
    b-c opposite it), dbl twice the triangle's area."""
    ux, uy, uz = p[b, 0] - p[a, 0], p[b, 1] - p[a, 1], p[b, 2] - p[a, 2]
    vx, vy, vz = p[c, 0] - p[a, 0], p[c, 1] - p[a, 1], p[c, 2] - p[a, 2]
    wx, wy, wz = vx - ux, vy - uy, vz - uz
    return (ux * vx + uy * vy + uz * vz) / dbl, wx * wx + wy * wy + wz * wz


@device
def _add_corner(p, lap, normal, area, signature, a, b, c, cot_a, cot_b, sq_b, cot_c,
                sq_c, obtuse, dbl, cx, cy, cz):  # pragma: no cover
    """Corner a of triangle a, b, c (cot_b, sq_b: the cotangent at b and the squared edge
    opposite it; likewise c): the edge b-c weighted by the cotangent at a into the
    Laplacian, the face's normal (twice its area long) and a's mixed area, and the
    half-edge a -> b into the boundary signature (+ hash(b) at a, - hash(a) at b: the
    paired half-edge b -> a cancels both, so only a boundary vertex keeps a nonzero
    signature)."""
    for d in range(3):
        w = cot_a * (p[b, d] - p[c, d])
        lap[b, d] += w
        lap[c, d] -= w
    normal[a, 0] += cx
    normal[a, 1] += cy
    normal[a, 2] += cz
    # Voronoi in a non-obtuse triangle: the two edges at a (a-c opposite b, a-b opposite
    # c); else half of the triangle's area at the obtuse corner and a quarter at the
    # others (a scalar chosen first: an array written inside a branch of an inlined
    # function makes numba reference-count the arrays on every call)
    voronoi = (sq_b * cot_b + sq_c * cot_c) / 8.0
    share = dbl / 4.0 if cot_a < 0.0 else dbl / 8.0
    area[a] += share if obtuse else voronoi
    signature[a] += _hash(b)
    signature[b] -= _hash(a)


@device
def _hash(i):  # pragma: no cover
    """A 64-bit hash of the vertex index i (splitmix64), for the boundary signature."""
    z = np.uint64(i) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


#: The mantissas a default curvature range is rounded up to (steps of at most 25%).
NICE = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)

#: The share of the high-poly's surface area whose |H| the default range covers.
RANGE_QUANTILE = 0.99


def curvature_range(curvature: MeanCurvature, diagonal: float) -> float:
    """The default |H| (1/object units) a curvature map stores as 0 (concave) and 1
    (convex), chosen once over the whole high-poly: the least of `NICE` times a power of
    ten (so that the maps of similar assets share a scale, losing at most a quarter of
    the contrast) below which
    `RANGE_QUANTILE` of the curved surface's area lies (each welded vertex weighted by
    its mixed area; flat parts, |H| under 1e-6 / `diagonal`, left out, so a box with
    rounded edges is scaled by its edges). A flat high-poly gets 1 / `diagonal` (its
    bounding-box diagonal, object units)."""
    mag = np.abs(curvature.welded)
    diagonal = diagonal if diagonal > 0 else 1.0
    curved = (curvature.area > 0) & (mag > 1e-6 / diagonal)
    if not curved.any():
        return nice_ceil(1.0 / diagonal)
    mag, weight = mag[curved], curvature.area[curved]
    lo = math.floor(math.log10(mag.min()))
    hi = math.ceil(math.log10(mag.max())) + 1
    edges = np.array([m * 10.0 ** e for e in range(lo, hi + 1) for m in NICE])
    # weight of each (edge[i-1], edge[i]]: a nice ceiling is the least edge >= a value
    at = np.searchsorted(edges, mag * (1 - 1e-12), side="left")
    cum = np.cumsum(np.bincount(at, weight, minlength=len(edges)))
    first = int(np.searchsorted(cum, RANGE_QUANTILE * cum[-1] * (1 - 1e-12)))
    return nice_ceil(float(edges[min(first, len(edges) - 1)]))


def nice_ceil(x: float) -> float:
    """The least of `NICE` times a power of ten that is >= x (x > 0)."""
    e = math.floor(math.log10(x))
    for m in (*NICE, 10.0):
        value = m * 10.0 ** e
        if value >= x * (1 - 1e-12):
            return float(f"{value:.12g}")
    return 10.0 ** (e + 1)
