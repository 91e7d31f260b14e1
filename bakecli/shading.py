"""shading.py: per-sample values of the maps, from the low-poly frame and the hit.

Conventions
-----------
- Object-space normal: the high-poly's interpolated vertex normal at the hit,
  renormalised, in the file's object coordinates.
- Tangent-space normal: the same vector in the low-poly's MikkTSpace frame. With N and T
  interpolated (not renormalised) and B = sign * cross(N, T), a MikkTSpace shader decodes
  ``n = normalize(t.x T + t.y B + t.z N)``; we store the exact inverse of that:
  ``t = normalize(sign(det) * [cross(B, N) . n, cross(N, T) . n, cross(T, B) . n])``
  with ``det = T . cross(B, N)``. The y component is negated for DirectX (`y_down`).
- Height: signed distance from the low-poly surface to the hit along the ray, object
  units, positive outward (the hit lies outside the low-poly).
- Hit attributes: the high-poly's per-corner table (hitattrs.py) at Embree's (u, v) on
  the hit triangle, every channel (`add_hit_attributes`).
"""

from __future__ import annotations

import math

import numpy as np

from ._numba import device, njit
from .barycentric import lerp3, unit3
from .maps.kind import HEIGHT, OBJECT_NORMAL, TANGENT_NORMAL, TEXTURE
from .normals import normalize as normalize_rows  # the one definition (normals.py)


def interpolate(corner_values: np.ndarray, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Barycentric interpolation of per-corner values.

    corner_values : (F, 3, C) float32; face : (n,) int; bary : (n, 2) weights (b1, b2) of
    corners 1 and 2. Returns (n, C) float32 ``a0 + b1 (a1 - a0) + b2 (a2 - a0)``.
    """
    c = corner_values[face]
    b1 = bary[:, 0:1].astype(np.float32, copy=False)
    b2 = bary[:, 1:2].astype(np.float32, copy=False)
    return c[:, 0] + b1 * (c[:, 1] - c[:, 0]) + b2 * (c[:, 2] - c[:, 0])


def dot_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) row-wise dot products."""
    return np.einsum("ij,ij->i", a, b)


def object_to_tangent(n: np.ndarray, N: np.ndarray, T: np.ndarray, B: np.ndarray,
                      y_down: bool = False) -> np.ndarray:
    """Object-space unit normals (n, 3) -> tangent-space unit normals, exact inverse of
    the MikkTSpace decode with the given frame (N, T not renormalised; B as decoded)."""
    r0 = np.cross(B, N)
    r1 = np.cross(N, T)
    r2 = np.cross(T, B)
    det_sign = np.where(dot_rows(T, r0) < 0, -1.0, 1.0).astype(np.float32)[:, None]
    t = np.stack([dot_rows(r0, n), dot_rows(r1, n), dot_rows(r2, n)], axis=1) * det_sign
    t = normalize_rows(t.astype(np.float32, copy=False))
    if y_down:
        t[:, 1] = -t[:, 1]
    return t


def tangent_to_object(t: np.ndarray, N: np.ndarray, T: np.ndarray, B: np.ndarray,
                      y_down: bool = False) -> np.ndarray:
    """The MikkTSpace decode: normalize(t.x T + t.y B + t.z N), for (n, 3) arrays."""
    ty = -t[:, 1:2] if y_down else t[:, 1:2]
    return normalize_rows(t[:, 0:1] * T + ty * B + t[:, 2:3] * N)


def bitangents(N: np.ndarray, T: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """Per-pixel bitangent B = sign * cross(N, T), with N and T as interpolated."""
    return np.cross(N, T) * sign[:, None]



@device
def sample_frame(frame_n, frame_t, frame_s, frame_b, f, b0, b1, b2,
                 per_vertex_b):  # pragma: no cover
    """The low-poly frame at barycentrics (b0, b1, b2) of face f, as a MikkTSpace shader
    builds it: N and T interpolated and NOT renormalised; B interpolated per vertex, or
    per pixel as sign * cross(N, T) with the interpolated sign. Returns 9 floats. The
    compiled kernels' form of `frames.LowFrames.frame_at`.

    Both bitangents are computed and one is picked: a device function that reads an
    array only inside a branch makes numba reference-count its arrays on every call,
    which made the shading kernel 3x slower."""
    n0, n1, n2 = lerp3(frame_n, f, b0, b1, b2)
    t0, t1, t2 = lerp3(frame_t, f, b0, b1, b2)
    p0, p1, p2 = lerp3(frame_b, f, b0, b1, b2)
    s = b0 * frame_s[f, 0, 0] + b1 * frame_s[f, 1, 0] + b2 * frame_s[f, 2, 0]
    sg = -1.0 if s < 0.0 else 1.0
    q0 = p0 if per_vertex_b else sg * (n1 * t2 - n2 * t1)
    q1 = p1 if per_vertex_b else sg * (n2 * t0 - n0 * t2)
    q2 = p2 if per_vertex_b else sg * (n0 * t1 - n1 * t0)
    return n0, n1, n2, t0, t1, t2, q0, q1, q2


@device
def encode_tangent(x, y, z, n0, n1, n2, t0, t1, t2, q0, q1, q2):  # pragma: no cover
    """Object-space unit vector (x, y, z) -> tangent space for frame N, T, B = q: the
    exact inverse of the decode normalize(t.x T + t.y B + t.z N). The inverse of [T B N]
    is, up to 1/det, the rows cross(B, N), cross(N, T), cross(T, B); the sign of det keeps
    the result facing +z. Returns a unit vector (OpenGL: +y = +V). A singular frame
    (T = 0 where opposite corner tangents of a sliver triangle cancel, or N = 0) maps
    every vector to zero; it gets (0, 0, 1), the neutral "no detail" value, instead."""
    r00 = q1 * n2 - q2 * n1
    r01 = q2 * n0 - q0 * n2
    r02 = q0 * n1 - q1 * n0
    r10 = n1 * t2 - n2 * t1
    r11 = n2 * t0 - n0 * t2
    r12 = n0 * t1 - n1 * t0
    r20 = t1 * q2 - t2 * q1
    r21 = t2 * q0 - t0 * q2
    r22 = t0 * q1 - t1 * q0
    ds = -1.0 if t0 * r00 + t1 * r01 + t2 * r02 < 0.0 else 1.0
    o0 = ds * (r00 * x + r01 * y + r02 * z)
    o1 = ds * (r10 * x + r11 * y + r12 * z)
    o2 = ds * (r20 * x + r21 * y + r22 * z)
    lo = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    if lo > 0.0:
        o0 /= lo
        o1 /= lo
        o2 /= lo
    else:
        o2 = 1.0
    return o0, o1, o2


def accumulate_samples(
    texel: np.ndarray, face: np.ndarray, bary: np.ndarray, hit_face: np.ndarray,
    hit_u: np.ndarray, hit_v: np.ndarray, height: np.ndarray, high_normals: np.ndarray,
    frame_n: np.ndarray, frame_t: np.ndarray | None, frame_s: np.ndarray | None,
    frame_b: np.ndarray | None, sums: dict[str, np.ndarray], count: np.ndarray, *,
    per_vertex_bitangent: bool = False, y_down: bool = False,
    attr_table: np.ndarray | None = None, attr_sums: np.ndarray | None = None,
    textures=None,
) -> None:
    """Shade the hit samples and add them into per-texel sums (compiled; in place).

    texel (n,) int: the sample's texel within the tile; face, bary: its low-poly triangle
    and (b1, b2); hit_face/hit_u/hit_v: the Embree hit (hit_face -1 = miss, skipped);
    height (n,) float32. high_normals (Fh, 3, 3) per-corner high-poly normals; frame_*
    (F, 3, 3) per-corner low-poly N, T, sign (F, 3, 1) and per-vertex B. `sums` maps
    what a sample contributes (`maps.kind.OBJECT_NORMAL`, `TANGENT_NORMAL`: (n_tex, 3)
    float32; `HEIGHT`: (n_tex,) float32) to the arrays it is added into; count (n_tex,)
    counts the hit samples per texel. The normals added are unit vectors (the caller
    renormalises the sums), exactly `object_to_tangent`'s. attr_table (Fh, 3, C) float32
    and attr_sums (n_tex, C) float32: the hit attributes' table and the tile's scratch
    sums (`hitattrs.HitAttributes`; None: none interpolated). textures: the high-poly's
    textures (`hightextures.HighTextures`: the texture map's colour at the hit's UV into
    `sums[TEXTURE]`, its normal map applied to the normals; None: none).
    """
    _shade_kernel(texel, face, bary, hit_face, hit_u, hit_v, height, *shade_arguments(
        high_normals, frame_n, frame_t, frame_s, frame_b, sums, count,
        per_vertex_bitangent, y_down, attr_table, attr_sums, textures))


def shade_arguments(high_normals: np.ndarray, frame_n: np.ndarray,
                    frame_t: np.ndarray | None, frame_s: np.ndarray | None,
                    frame_b: np.ndarray | None, sums: dict[str, np.ndarray],
                    count: np.ndarray, per_vertex_bitangent: bool, y_down: bool,
                    attr_table: np.ndarray | None = None,
                    attr_sums: np.ndarray | None = None, textures=None) -> tuple:
    """The trailing arguments of the shading kernels (`_shade_kernel`, the fused tile
    pass), in order: the frames and sums the requested maps need, stand-ins for the
    others; the hit attributes' (F, 3, C) table, whether any is wanted and the
    tile's (n_tex, C) scratch sums (hitattrs.py), stand-ins when `attr_sums` is None;
    last the high-poly's textures (`hightextures.HighTextures.kernel_arguments`: its
    arrays, whether the texture map and the normal-map transfer are wanted, and the
    texture map's (n_tex, 3) sums), stand-ins when `textures` is None."""
    dummy3 = np.zeros((1, 3), np.float32)
    dummy1 = np.zeros(1, np.float32)
    want_obj = OBJECT_NORMAL in sums
    want_tan = TANGENT_NORMAL in sums
    want_h = HEIGHT in sums
    if want_tan:
        assert frame_t is not None and frame_s is not None and frame_b is not None
    # the sign's stand-in is contiguous like a real sign array (F, 3, 1), so that bakes
    # with and without a tangent map (and the winding probe) share one compiled kernel
    return (high_normals, frame_n, frame_t if want_tan else frame_n,
            frame_s if want_tan else np.ascontiguousarray(frame_n[:, :, :1]),
            frame_b if want_tan else frame_n,
            want_obj, want_tan, want_h, per_vertex_bitangent, y_down,
            sums.get(OBJECT_NORMAL, dummy3), sums.get(TANGENT_NORMAL, dummy3),
            sums.get(HEIGHT, dummy1), count,
            *(_NO_ATTRIBUTE if attr_sums is None or attr_table is None
              else (attr_table, True, attr_sums)),
            *_texture_arguments(textures, sums))


def _texture_arguments(textures, sums: dict[str, np.ndarray]) -> tuple:
    """(texture arrays, want_color, want_nmap, color sums) of the kernels: the high's
    textures (`hightextures.HighTextures`) for a bake that reads them, else stand-ins
    of the same types (`_NO_TEXTURE_ARRAYS`)."""
    if textures is None:
        return _NO_TEXTURE_ARRAYS, False, False, np.zeros((1, 3), np.float32)
    want_color = textures.color_wanted and TEXTURE in sums
    want_nmap = textures.normal_wanted and (OBJECT_NORMAL in sums or TANGENT_NORMAL in sums)
    return (textures.arrays, want_color, want_nmap,
            sums[TEXTURE] if want_color else np.zeros((1, 3), np.float32))


#: The stand-ins of `hightextures.HighTextures.arrays`: `NO_TEXTURES`' arrays, written
#: out here (importing hightextures would close an import cycle through frames.py); the
#: same types, so one compiled kernel serves bakes with and without textures
#: (tests/test_texture_transfer.py checks that they are NO_TEXTURES' own).
_NO_TEXTURE_ARRAYS = (np.zeros((1, 3, 2), np.float32), np.zeros((1, 3, 4), np.float32),
                      np.zeros((1, 3), np.float32), np.array([[0, 1, 1, 0, 0]], np.int64),
                      np.full(1, -1, np.int32), np.zeros((1, 3), np.float32),
                      np.array([[0, 1, 1, 0, 0]], np.int64), np.full(1, -1, np.int32),
                      np.array([[1.0, 0, 0, 0, 1, 0, -np.inf, np.inf, -np.inf, np.inf]]),
                      np.array([[1.0, 0, 0, 0, 1, 0, -np.inf, np.inf, -np.inf, np.inf]]))


#: The stand-ins of the hit attributes' arguments: the (1, 3, 1) table, not wanted,
#: (1, 1) sums; the same types as real ones, so one compiled kernel serves every bake.
_NO_ATTRIBUTE = (np.zeros((1, 3, 1), np.float32), False, np.zeros((1, 1), np.float32))


@njit(cache=True, nogil=True)
def _shade_kernel(texel, face, bary, hit_face, hit_u, hit_v, height, high_normals,
                  frame_n, frame_t, frame_s, frame_b, want_obj, want_tan, want_h,
                  per_vertex_b, y_down, sum_obj, sum_tan, sum_h, count, attr_table,
                  want_attr, sum_attr, tex, want_color, want_nmap,
                  sum_color):  # pragma: no cover
    for i in range(face.shape[0]):
        hf = hit_face[i]
        if hf < 0:
            continue
        k = texel[i]
        count[k] += 1
        if want_h:
            sum_h[k] += height[i]
        if want_attr:
            add_hit_attributes(sum_attr, k, attr_table, hf, hit_u[i], hit_v[i])
        if want_color:
            add_texture_color(sum_color, k, tex, hf, hit_u[i], hit_v[i])
        if not (want_obj or want_tan):
            continue
        n0, n1, n2 = hit_normal(tex, hf, hit_u[i], hit_v[i], high_normals, want_nmap)
        t0, t1, t2 = tangent_of(n0, n1, n2, face[i], bary[i, 0], bary[i, 1], frame_n,
                                frame_t, frame_s, frame_b, per_vertex_b, y_down)
        if want_obj:
            sum_obj[k, 0] += n0
            sum_obj[k, 1] += n1
            sum_obj[k, 2] += n2
        if want_tan:
            sum_tan[k, 0] += t0
            sum_tan[k, 1] += t1
            sum_tan[k, 2] += t2


@device
def add_hit_attributes(sum_attr, k, table, hf, u, v):  # pragma: no cover
    """Add the per-corner `table` (F, 3, C) at Embree's (u, v) of high-poly face hf,
    weights (1 - u - v, u, v) of corners 0, 1, 2, into row k of `sum_attr` (n, C): every
    channel (hitattrs.py). The one expression of both paths, so they agree bit for bit."""
    w0 = 1.0 - u - v
    for c in range(table.shape[2]):
        sum_attr[k, c] += w0 * table[hf, 0, c] + u * table[hf, 1, c] + v * table[hf, 2, c]


@device
def tangent_of(n0, n1, n2, f, b1, b2, frame_n, frame_t, frame_s, frame_b, per_vertex_b,
               y_down):  # pragma: no cover
    """Object-space unit vector (n0, n1, n2) in the low-poly's tangent frame at (b1, b2)
    of face f (`sample_frame`, `encode_tangent`; green negated for `y_down`).

    The kernels compute it for every hit, also in a bake without a tangent map (frame_t
    and the others are then stand-ins): with no branch around its array reads, numba
    compiles this inlined function without reference-counting its arrays (see
    `sample_frame`)."""
    N0, N1, N2, T0, T1, T2, B0, B1, B2 = sample_frame(
        frame_n, frame_t, frame_s, frame_b, f, 1.0 - b1 - b2, b1, b2, per_vertex_b)
    t0, t1, t2 = encode_tangent(n0, n1, n2, N0, N1, N2, T0, T1, T2, B0, B1, B2)
    return t0, -t1 if y_down else t1, t2


@device
def hit_uv(uv, hf, u, v, uv_set):  # pragma: no cover
    """The high-poly's UV (s, t) of set `uv_set` at Embree's (u, v) of face hf; `uv`
    (F, 3, 2 S), each set's (s, t) in turn (`hightextures.HighTextures.uv`)."""
    w0 = 1.0 - u - v
    a = 2 * uv_set
    return (w0 * uv[hf, 0, a] + u * uv[hf, 1, a] + v * uv[hf, 2, a],
            w0 * uv[hf, 0, a + 1] + u * uv[hf, 1, a + 1] + v * uv[hf, 2, a + 1])


@device
def texture_at(texels, table, xform, ti, s, t):  # pragma: no cover
    """Texture `ti` of a texture set at the mesh's UV (s, t) (v up), as its sampler reads
    it (`hightextures.TextureSet`): the UV (of the set `table`'s last column names,
    read by the caller: `hit_uv`) transformed by row ti of `xform` (M, 10) (the
    affine a..f, then clamped to [s_lo, s_hi] x [t_lo, t_hi]: a clamped axis to its
    edge texels' centres, the others to +-inf), then read bilinear (or nearest where
    `table`'s filter column is 1) repeating; a mirrored axis is an image laid out
    mirrored twice over and a UV halved (built on load), so one repeating lookup reads
    every sampler. `table` (M, 5) int64: first texel, width, height, filter, UV set;
    `texels` (N, 3) float32 every image's rows top (v = 1) first. Texel (i, j) of a
    W x H image is centred at u = (j + 0.5) / W, v = 1 - (i + 0.5) / H, so a UV at a
    texel's centre reads that texel exactly, and the wrap takes the UV's place in its
    repeat first, so no integer division wraps it. No branch but the index fix-ups:
    branches here made every sample slower, bakes without a texture too (shading
    microbench)."""
    ss = min(max(xform[ti, 0] * s + xform[ti, 1] * t + xform[ti, 2], xform[ti, 6]),
             xform[ti, 7])
    tt = min(max(xform[ti, 3] * s + xform[ti, 4] * t + xform[ti, 5], xform[ti, 8]),
             xform[ti, 9])
    first = table[ti, 0]
    w = table[ti, 1]
    h = table[ti, 2]
    linear = 1.0 - table[ti, 3]  # 0 for nearest: the texel the UV lies in, weight 1
    # x, y in [-0.5, w - 0.5) and [-0.5, h - 0.5) (bilinear), the texel left of / above
    # them -1 to w - 1
    x = (ss - math.floor(ss)) * w - 0.5 * linear
    y = (math.ceil(tt) - tt) * h - 0.5 * linear
    fx = math.floor(x)
    fy = math.floor(y)
    ax = (x - fx) * linear
    ay = (y - fy) * linear
    x0 = int(fx)
    y0 = int(fy)
    x0 = w - 1 if x0 < 0 else (x0 if x0 < w else w - 1)
    y0 = h - 1 if y0 < 0 else (y0 if y0 < h else h - 1)
    x1 = x0 + 1 if x0 + 1 < w else 0
    y1 = y0 + 1 if y0 + 1 < h else 0
    i00 = first + y0 * w + x0
    i01 = first + y0 * w + x1
    i10 = first + y1 * w + x0
    i11 = first + y1 * w + x1
    w00 = (1.0 - ax) * (1.0 - ay)
    w01 = ax * (1.0 - ay)
    w10 = (1.0 - ax) * ay
    w11 = ax * ay
    return (w00 * texels[i00, 0] + w01 * texels[i01, 0] + w10 * texels[i10, 0]
            + w11 * texels[i11, 0],
            w00 * texels[i00, 1] + w01 * texels[i01, 1] + w10 * texels[i10, 1]
            + w11 * texels[i11, 1],
            w00 * texels[i00, 2] + w01 * texels[i01, 2] + w10 * texels[i10, 2]
            + w11 * texels[i11, 2])


@device
def add_texture_color(sum_color, k, tex, hf, u, v):  # pragma: no cover
    """Add the high-poly's colour texture (linear RGB) at the hit's UV into row k of
    `sum_color`; a face whose material has no texture adds black. `tex` is
    `hightextures.HighTextures.arrays`."""
    ti = tex[4][hf]
    keep = 1.0 if ti >= 0 else 0.0
    ti = ti if ti >= 0 else 0
    s, t = hit_uv(tex[0], hf, u, v, tex[3][ti, 4])
    c0, c1, c2 = texture_at(tex[2], tex[3], tex[8], ti, s, t)
    sum_color[k, 0] += keep * c0
    sum_color[k, 1] += keep * c1
    sum_color[k, 2] += keep * c2


@device
def hit_normal(tex, hf, u, v, high_normals, want_nmap):  # pragma: no cover
    """The high-poly's object-space unit normal at the hit: its corner normals
    interpolated at Embree's (u, v) on face hf, or with its normal map applied
    (`mapped_normal`) where `want_nmap` and the face has one. One normal a hit, encoded
    once (`tangent_of`): the normal-map transfer added 85 ns a sample when the unmapped
    normal was encoded first and then replaced, 46 ns now (shading microbench)."""
    if want_nmap and tex[7][hf] >= 0:
        return mapped_normal(tex, hf, u, v, high_normals)
    return unit3(lerp3(high_normals, hf, 1.0 - u - v, u, v))  # (u, v) weigh corners 1, 2


@device
def mapped_normal(tex, hf, u, v, high_normals):  # pragma: no cover
    """The high-poly's normal at the hit with its tangent-space normal map applied, in
    object space: the map's vector t at the hit's UV, decoded in the high-poly's own
    tangent frame (`hightextures._high_tangents`: the file's TANGENT, else MikkTSpace) as
    a shader decodes it, normalize(t.x T + t.y B + t.z N) with N (the high's corner
    normals) and T interpolated, not renormalised, and B =
    sign * cross(N, T) (per pixel). The face must have a normal map (tex[7][hf] >= 0).
    A zero result (a degenerate frame) gives the unmapped normal."""
    w0 = 1.0 - u - v
    N0, N1, N2 = lerp3(high_normals, hf, w0, u, v)
    tan = tex[1]
    T0 = w0 * tan[hf, 0, 0] + u * tan[hf, 1, 0] + v * tan[hf, 2, 0]
    T1 = w0 * tan[hf, 0, 1] + u * tan[hf, 1, 1] + v * tan[hf, 2, 1]
    T2 = w0 * tan[hf, 0, 2] + u * tan[hf, 1, 2] + v * tan[hf, 2, 2]
    sg = w0 * tan[hf, 0, 3] + u * tan[hf, 1, 3] + v * tan[hf, 2, 3]
    sg = -1.0 if sg < 0.0 else 1.0
    B0 = sg * (N1 * T2 - N2 * T1)
    B1 = sg * (N2 * T0 - N0 * T2)
    B2 = sg * (N0 * T1 - N1 * T0)
    s, t = hit_uv(tex[0], hf, u, v, 0)
    x, y, z = texture_at(tex[5], tex[6], tex[9], tex[7][hf], s, t)
    m0, m1, m2 = unit3((x * T0 + y * B0 + z * N0, x * T1 + y * B1 + z * N1,
                        x * T2 + y * B2 + z * N2))
    if m0 == 0.0 and m1 == 0.0 and m2 == 0.0:
        return unit3((N0, N1, N2))
    return m0, m1, m2


def finish_averages(sums: np.ndarray, count: np.ndarray, *, normalise: bool,
                    background: tuple[float, ...] | None = None) -> int:
    """In place: (n, C) per-texel sums -> averages. Normals (`normalise`) are scaled to
    unit length (the mean direction); other values are divided by their count. Texels
    with no sample get `background` (default 0); padding later overwrites those near an
    island.

    A normal texel whose unit samples cancel exactly also gets `background`. It happens
    on a fold of the low-poly, where its interpolated normal passes through zero and
    flips: the tangent frames on either side are mirror images, and so are the samples'
    tangent-space normals. For a tangent-space map the background (0, 0, 1) means no
    detail, which decodes to the interpolated normal itself. Returns how many texels
    cancelled (for an object-space map the caller gives them a unit normal:
    accumulate.settle_cancelled)."""
    bg = np.zeros(sums.shape[1]) if background is None else np.asarray(background, float)
    return int(_finish_kernel(sums, count, normalise, bg))


@njit(cache=True, nogil=True)
def _finish_kernel(sums, count, normalise, background):  # pragma: no cover
    cancelled = 0
    for i in range(sums.shape[0]):
        if count[i] == 0:
            for c in range(sums.shape[1]):
                sums[i, c] = background[c]
            continue
        if normalise:
            ss = 0.0
            for c in range(sums.shape[1]):
                ss += sums[i, c] * sums[i, c]
            if ss > 0.0:
                inv = 1.0 / math.sqrt(ss)
                for c in range(sums.shape[1]):
                    sums[i, c] *= inv
            else:
                cancelled += 1
                for c in range(sums.shape[1]):
                    sums[i, c] = background[c]
        else:
            for c in range(sums.shape[1]):
                sums[i, c] /= count[i]
    return cancelled
