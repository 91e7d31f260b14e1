"""rasterize.py: which UV triangle covers each texel sample, and where inside it.

Texture space conventions
-------------------------
A map is W x H texels. UV (u, v) in [0, 1]^2 with v up maps to continuous texel
coordinates ``x = u * W`` (columns, left to right) and ``y = (1 - v) * H`` (rows, top
to bottom), so row 0 is the top of the image (v = 1). Texel (row i, column j) spans
[j, j+1) x [i, i+1); its centre is (j + 0.5, i + 0.5).

Each texel holds S supersamples at fixed offsets inside it (`sample_offsets`). A
sample is covered when it falls inside a UV triangle; it then gets that triangle's
index and the barycentric weights (b1, b2) of its second and third corner, so that any
per-corner attribute a interpolates as ``a0 + b1 (a1 - a0) + b2 (a2 - a0)``.

UVs outside [0, 1] wrap (repeat addressing, what engines sample with by default): a
triangle at u in [1, 2] lands where u - 1 would.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ._numba import njit

#: Barycentric margin under which a second triangle on a sample counts as a shared edge,
#: not an overlap.
_OVERLAP_MARGIN = 1e-4


def sample_offsets(samples: int) -> np.ndarray:
    """(S, 2) float64 sample positions inside a texel, as (x, y) in [0, 1).

    S = n^2 points on an n x n stratified grid, rotated by atan(1/2) (the rotated-grid
    pattern: no two samples share a row or a column, which anti-aliases near-horizontal
    and near-vertical edges better than an aligned grid) and wrapped back into the texel,
    which keeps exactly one sample per stratum. S = 1 is the texel centre. The pattern is
    fixed, so bakes are deterministic.
    """
    n = int(round(math.sqrt(samples)))
    if n * n != samples or n < 1:
        raise ValueError(f"samples must be a square number, got {samples}")
    if n == 1:
        return np.array([[0.5, 0.5]])
    g = (np.arange(n) + 0.5) / n - 0.5
    gx, gy = np.meshgrid(g, g, indexing="xy")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    angle = math.atan(0.5)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return np.mod(pts @ rot.T + 0.5, 1.0)


def uv_to_texel(uvs: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """UV (..., 2) with v up -> continuous texel coordinates (x = column, y = row)."""
    w, h = size
    out = np.empty(uvs.shape, dtype=np.float64)
    out[..., 0] = uvs[..., 0] * w
    out[..., 1] = (1.0 - uvs[..., 1]) * h
    return out


def wrap_triangles(tri_xy: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Move texel-space triangles into the texture by whole tiles, copying those that
    straddle its border so every covered sample is reached (repeat addressing).

    Parameters
    ----------
    tri_xy : (F, 3, 2) float64 texel coordinates.

    Returns
    -------
    tris : (T, 3, 2) float64, each overlapping [0, W) x [0, H).
    face : (T,) int64, the original triangle of each.
    """
    w, h = size
    tile = np.array([w, h], dtype=np.float64)
    lo = tri_xy.min(axis=1)
    shift = np.floor(lo / tile)  # whole tiles to move each triangle by
    base = tri_xy - (shift * tile)[:, None, :]
    hi = base.max(axis=1)
    # a triangle reaching past the right or bottom edge also covers texels of the next
    # tile over: add shifted copies (up to the number of tiles it spans).
    # (a triangle whose UVs are not finite gets a span of 1 and covers nothing; its
    # NaN cast to int64 must not print numpy's RuntimeWarning on stderr)
    with np.errstate(invalid="ignore", over="ignore"):
        span = np.maximum(np.ceil(hi / tile).astype(np.int64), 1)
    inside = (span[:, 0] == 1) & (span[:, 1] == 1)
    tris = [base[inside]]
    faces = [np.nonzero(inside)[0]]
    for f in np.nonzero(~inside)[0]:  # rare: only triangles crossing a texture edge
        for sx in range(span[f, 0]):
            for sy in range(span[f, 1]):
                tris.append(base[f][None] - tile * np.array([sx, sy]))
                faces.append(np.array([f]))
    return np.concatenate(tris), np.concatenate(faces).astype(np.int64)


class TriangleIndex:
    """Texel-space triangles sorted by their first row, for fast selection per tile.

    tri_xy : (F, 3, 2) texel coordinates (`uv_to_texel`). faces : (F,) the face index
    each triangle stands for (default 0..F-1). wrap : move the triangles into the map by
    whole tiles (repeat addressing, `wrap_triangles`); False (a UDIM tile) leaves them
    where they are, so the rasteriser clips each at the map's borders."""

    def __init__(self, tri_xy: np.ndarray, size: tuple[int, int],
                 faces: np.ndarray | None = None, wrap: bool = True) -> None:
        if wrap:
            tris, face = wrap_triangles(tri_xy, size)
        else:
            tris, face = np.asarray(tri_xy, np.float64), np.arange(len(tri_xy))
        if faces is not None:
            face = np.asarray(faces, np.int64)[face]
        ymin = tris[:, :, 1].min(axis=1)
        ymax = tris[:, :, 1].max(axis=1)
        order = np.argsort(ymin, kind="stable")
        self.size = size
        self.tris = np.ascontiguousarray(tris[order])
        self.face = np.ascontiguousarray(face[order])
        self.ymin = ymin[order]
        self.ymax = ymax[order]
        self.max_height = float((self.ymax - self.ymin).max()) if len(order) else 0.0

    def rows(self, row0: int, row1: int) -> np.ndarray:
        """Indices (into self.tris) of triangles whose row range meets [row0, row1)."""
        lo = np.searchsorted(self.ymin, row0 - self.max_height - 1.0, side="left")
        hi = np.searchsorted(self.ymin, row1, side="left")
        cand = np.arange(lo, hi)
        return cand[self.ymax[cand] >= row0]


def rasterize_tile(
    index: TriangleIndex, row0: int, row1: int, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int]:
    """Rasterise the texel rows [row0, row1) of the whole width.

    Returns
    -------
    face : (S, rows, W) int32, covering triangle per sample, -1 where none.
    bary : (S, rows, W, 2) float32, (b1, b2) of each covered sample.
    overlaps : number of samples strictly inside more than one triangle (each counted
        once, however many triangles cover it).
    """
    w, _ = index.size
    sel = index.rows(row0, row1)
    s = len(offsets)
    face = np.full((s, row1 - row0, w), -1, dtype=np.int32)
    bary = np.zeros((s, row1 - row0, w, 2), dtype=np.float32)
    counted = np.zeros((s, row1 - row0, w), dtype=np.bool_)  # samples already overlapping
    overlaps = _raster_kernel(
        index.tris[sel], index.face[sel], row0, row1, w, np.ascontiguousarray(offsets),
        face, bary, counted,
    )
    return face, bary, int(overlaps)


@njit(cache=True, nogil=True)
def _raster_kernel(tris, tri_face, row0, row1, width, offsets, face, bary,
                   counted):  # pragma: no cover
    overlaps = 0
    ns = offsets.shape[0]
    for t in range(tris.shape[0]):
        ax, ay = tris[t, 0, 0], tris[t, 0, 1]
        e1x, e1y = tris[t, 1, 0] - ax, tris[t, 1, 1] - ay
        e2x, e2y = tris[t, 2, 0] - ax, tris[t, 2, 1] - ay
        det = e1x * e2y - e1y * e2x  # twice the signed UV area, in texels^2
        if abs(det) < 1e-12:
            continue  # zero-area UV triangle: it owns no texels
        inv = 1.0 / det
        xmin = min(ax, ax + e1x, ax + e2x)
        xmax = max(ax, ax + e1x, ax + e2x)
        ymin = min(ay, ay + e1y, ay + e2y)
        ymax = max(ay, ay + e1y, ay + e2y)
        r_lo = max(row0, int(math.floor(ymin - 1.0)))
        r_hi = min(row1, int(math.ceil(ymax + 1.0)))
        c_lo = max(0, int(math.floor(xmin - 1.0)))
        c_hi = min(width, int(math.ceil(xmax + 1.0)))
        f = tri_face[t]
        for r in range(r_lo, r_hi):
            for c in range(c_lo, c_hi):
                for k in range(ns):
                    px = c + offsets[k, 0] - ax
                    py = r + offsets[k, 1] - ay
                    # p = a + b1 e1 + b2 e2, solved by Cramer's rule
                    b1 = (px * e2y - py * e2x) * inv
                    b2 = (e1x * py - e1y * px) * inv
                    b0 = 1.0 - b1 - b2
                    if b1 < 0.0 or b2 < 0.0 or b0 < 0.0:
                        continue
                    rr = r - row0
                    if face[k, rr, c] >= 0:
                        # a sample strictly inside a second triangle overlaps; one in a
                        # third or fourth is the same sample: count it once
                        if min(b0, min(b1, b2)) > 1e-4 and not counted[k, rr, c]:
                            counted[k, rr, c] = True
                            overlaps += 1
                        continue
                    face[k, rr, c] = f
                    bary[k, rr, c, 0] = b1
                    bary[k, rr, c, 1] = b2
    return overlaps


#: Texels per side of the square blocks rays are traced in (see `ray_order`).
RAY_BLOCK = 4


@functools.lru_cache(maxsize=8)
def ray_order(samples: int, rows: int, width: int, block: int = RAY_BLOCK) -> np.ndarray:
    """The order to trace a tile's samples in: a permutation of the flat indices of its
    (samples, rows, width) arrays.

    Blocks of `block` x `block` texels, left to right and top to bottom; within a block,
    sample pass by sample pass, each in row order. Neighbouring rays then start close
    together and point almost the same way, so Embree walks the same BVH nodes for them
    one after another (warm caches). With 16-ray packets (embree.py) a 4 x 4 block's
    sample pass is one packet. The packets are traced incoherently: Embree's coherent
    mode, which this order was first tuned for, loses hits (see embree.py). The
    order is fixed, so bakes stay deterministic.
    """
    s, r, c = np.meshgrid(np.arange(samples), np.arange(rows), np.arange(width), indexing="ij")
    blocks_per_row = -(-width // block)
    key = (((r // block) * blocks_per_row + c // block) * samples + s) * block * block + (
        (r % block) * block + c % block)
    order = np.argsort(key.ravel(), kind="stable")
    order.setflags(write=False)
    return order


def coverage_mask(faces_uv: np.ndarray, size: tuple[int, int], samples: int = 1,
                  wrap: bool = True) -> np.ndarray:
    """(H, W) bool: texels with at least one covered sample, for per-corner UVs (F, 3, 2)
    (`wrap`: UVs outside [0, 1] repeat into the map; False clips them, as a UDIM tile)."""
    index = TriangleIndex(uv_to_texel(faces_uv, size), size, wrap=wrap)
    face, _, _ = rasterize_tile(index, 0, size[1], sample_offsets(samples))
    return (face >= 0).any(axis=0)
