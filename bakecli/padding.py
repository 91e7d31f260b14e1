"""padding.py: extend every UV island outward by N texels with its edge colours.

Mip-mapping and bilinear filtering read texels just outside an island; if those hold
background, a dark or wrong-coloured seam appears. Each empty texel within `radius`
texels (Euclidean) of a filled one takes the value of its nearest filled texel, found
with an exact Euclidean feature transform: per column the nearest filled row, then per
row the lower envelope of parabolas (Felzenszwalb & Huttenlocher, "Distance Transforms
of Sampled Functions", 2012), compiled and run without the GIL. It replaced
scipy.ndimage.distance_transform_edt, which gives the same distances but took 8x longer
here and holds the GIL.

Which texels are filled is each map kind's (`MapKind.padding_from`: those a ray hit, or
every covered one); `padding_groups` groups a bake's maps by that mask.

Memory stays bounded for 8K maps: the transform runs over bands of rows with a halo of
`radius` rows above and below, which is exact because no texel farther than `radius`
away can be nearest within `radius`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ._numba import njit
from .system import available_cores

BAND_ROWS = 512


def nearest_filled(filled: np.ndarray, radius: int, row0: int = 0, row1: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For the rows [row0, row1): the empty texels within `radius` of a filled one, and
    the (row, col) of that nearest filled texel in the full image.

    Returns (rows, cols, (src_rows, src_cols)) of the texels to fill, as int arrays.
    """
    h = filled.shape[0]
    row1 = h if row1 is None else row1
    lo = max(0, row0 - radius)
    hi = min(h, row1 + radius)
    band = filled[lo:hi]
    if not band.any():
        empty = np.zeros(0, np.int64)
        return empty, empty, (empty, empty)
    src_r, src_c, d2 = feature_transform(band, radius)
    inner = slice(row0 - lo, row1 - lo)
    take = (d2[inner] > 0) & (d2[inner] <= radius * radius)
    rr, cc = np.nonzero(take)
    return rr + row0, cc, (src_r[inner][rr, cc].astype(np.int64) + lo,
                           src_c[inner][rr, cc].astype(np.int64))


def feature_transform(filled: np.ndarray, radius: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact nearest filled texel of every texel, up to `radius` (Euclidean).

    filled : (H, W) bool. Returns src_row, src_col (H, W) int32 and the squared
    distance d2 (H, W) int64: 0 on filled texels, -1 (sources -1) where no filled texel
    lies within `radius`. Ties are broken by a fixed rule (deterministic).
    """
    h, w = filled.shape
    src_r = np.empty((h, w), np.int32)
    src_c = np.empty((h, w), np.int32)
    d2 = np.empty((h, w), np.int64)
    _feature_kernel(np.ascontiguousarray(filled), int(radius), src_r, src_c, d2)
    return src_r, src_c, d2


@njit(cache=True, nogil=True)
def _feature_kernel(filled, radius, src_r, src_c, d2):  # pragma: no cover
    h, w = filled.shape
    far = radius + 1  # anything farther can never be taken
    # pass 1, per column: the nearest filled row (g = its distance), within `radius`
    # (scanned row by row, keeping each column's last filled row: cache-friendly)
    col_row = np.full((h, w), -1, np.int32)
    g = np.full((h, w), far, np.int32)
    last = np.full(w, -(1 << 30), np.int64)
    for y in range(h):
        for x in range(w):
            if filled[y, x]:
                last[x] = y
            if y - last[x] <= radius:
                col_row[y, x] = last[x]
                g[y, x] = y - last[x]
    nxt = np.full(w, 1 << 30, np.int64)
    for y in range(h - 1, -1, -1):
        for x in range(w):
            if filled[y, x]:
                nxt[x] = y
            if nxt[x] - y < g[y, x]:
                col_row[y, x] = nxt[x]
                g[y, x] = nxt[x] - y
    # pass 2, per row: d2(x) = min over q of (x - q)^2 + g(q)^2, the lower envelope of
    # the parabolas rooted at the columns q that have a filled texel within `radius`
    v = np.empty(w, np.int64)
    z = np.empty(w + 1, np.float64)
    for y in range(h):
        k = -1
        for q in range(w):
            if g[y, q] >= far:
                continue
            fq = np.int64(g[y, q]) * g[y, q]
            s = 0.0
            while k >= 0:
                p = v[k]
                fp = np.int64(g[y, p]) * g[y, p]
                s = ((fq + q * q) - (fp + p * p)) / (2.0 * (q - p))
                if s <= z[k]:
                    k -= 1
                else:
                    break
            k += 1
            v[k] = q
            z[k] = -1e300 if k == 0 else s
            z[k + 1] = 1e300
        if k < 0:
            for x in range(w):
                src_r[y, x] = -1
                src_c[y, x] = -1
                d2[y, x] = -1
            continue
        j = 0
        for x in range(w):
            while z[j + 1] < x:
                j += 1
            p = v[j]
            dd = (x - p) * (x - p) + np.int64(g[y, p]) * g[y, p]
            if dd > radius * radius:
                src_r[y, x] = -1
                src_c[y, x] = -1
                d2[y, x] = -1
            else:
                src_r[y, x] = col_row[y, p]
                src_c[y, x] = p
                d2[y, x] = dd


def pad_maps(maps: list[np.ndarray], filled: np.ndarray, radius: int,
             threads: int | None = None) -> None:
    """Fill, in place, the texels of each (H, W[, C]) map within `radius` of `filled`.

    Bands of rows run on `threads` threads; each band's feature transform and copies are
    compiled and run without the GIL. No maps, no work (a streaming bake pads its maps
    band by band instead: `pad_rows`, mapstream.py)."""
    if radius <= 0 or not maps or not filled.any():
        return
    h = filled.shape[0]

    def pad_band(r0: int) -> None:
        # bands write only their own empty texels and read only filled ones: no races
        pad_rows(maps, filled, radius, r0, min(h, r0 + BAND_ROWS))

    bands = list(range(0, h, BAND_ROWS))
    workers = min(len(bands), threads or available_cores())
    if workers <= 1:
        for r0 in bands:
            pad_band(r0)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(pad_band, bands))


def padding_groups(maps: dict[str, np.ndarray], sources: dict[str, np.ndarray]
                   ) -> list[tuple[list[np.ndarray], np.ndarray]]:
    """The maps (name -> array) grouped by the mask padding fills them from (`sources`,
    name -> mask): [(arrays, mask)], in the maps' order, one group per distinct mask."""
    groups: list[tuple[list[np.ndarray], np.ndarray]] = []
    for name, array in maps.items():
        mask = sources[name]
        for arrays, m in groups:
            if m is mask:
                arrays.append(array)
                break
        else:
            groups.append(([array], mask))
    return groups


def pad_rows(maps: list[np.ndarray], filled: np.ndarray, radius: int, row0: int,
             row1: int) -> None:
    """Pad rows [row0, row1) of each (H, W[, C]) map in place (see `pad_maps`).

    Reads `filled` and the maps' filled texels only in rows [row0 - radius, row1 +
    radius): a bake that streams its maps pads a band as soon as the rows a halo of
    `radius` below it are averaged, and may drop rows more than `radius` above it. The
    result does not depend on how the rows are split into bands."""
    h = filled.shape[0]
    lo, hi = max(0, row0 - radius), min(h, row1 + radius)
    band = filled[lo:hi]
    if radius <= 0 or row1 <= row0 or not band.any():
        return
    src_r, src_c, d2 = feature_transform(band, radius)
    for m in maps:
        _fill_kernel(m if m.ndim == 3 else m[..., None], src_r, src_c, d2, lo, row0, row1)


@njit(cache=True, nogil=True)
def _fill_kernel(m, src_r, src_c, d2, lo, row0, row1):  # pragma: no cover
    # rows [row0, row1) of m take their nearest filled texel's value where the band's
    # transform (rows from `lo`) found one within the radius (d2 > 0; 0 = filled itself)
    for y in range(row0, row1):
        by = y - lo
        for x in range(m.shape[1]):
            if d2[by, x] > 0:
                sy = src_r[by, x] + lo
                sx = src_c[by, x]
                for c in range(m.shape[2]):
                    m[y, x, c] = m[sy, sx, c]
