"""secondary.py: rays cast from the primary hits: ambient occlusion, bent normals, thickness.

For each sample whose primary ray hit the high-poly, at the hit point p with the
high-poly's interpolated shading normal n and its triangle's geometric normal g (turned
to n's side):

- Occlusion (`ao`, `bent-normal-*`): `rays` directions over the hemisphere around n,
  cosine-weighted, each an occlusion query from p + eps g over [0, ao_distance]. The
  sample's AO is the fraction of them that reach ao_distance unblocked: with
  cosine-weighted directions that fraction estimates the cosine-weighted unoccluded
  fraction of the hemisphere (1 = open). Its bent normal is the normalised sum of the
  unblocked directions (n itself where every one is blocked), in object space or in the
  low-poly's MikkTSpace frame at the sample (as the tangent-space normal map encodes).
- Thickness: `rays` directions around -n, cosine-weighted, each traced from p - eps g
  into the object over [0, thickness_distance]: the distance to the next surface, or
  thickness_distance where none lies within it. The sample's thickness is their mean
  over thickness_distance (1 = thick). On a sphere of radius r from inside, the
  cosine-weighted mean chord is 4r/3.

Directions come from the two-dimensional Sobol' sequence, a (0, 2)-sequence: sample s of
a texel takes its points s * rays .. (s + 1) * rays - 1, one aligned block, so with a
power of two each sample's directions are a stratified (0, m, 2)-net and so are the
texel's all together (with the default 4 samples of 16 rays, its 64 directions). They
are scrambled by a hash of the texel's index in the whole map (u1 by a digital shift,
its bits XOR a mask; u2 by a Cranley-Patterson shift, mod 1), mapped to the disk by the
polar map (radius sqrt(u1), azimuth 2 pi u2: area-preserving) and lifted to the
hemisphere (Malley's method: cosine-weighted). Both scrambles keep the points a net (the
XOR permutes u1's dyadic intervals; the shift turns the azimuth, where 1 and 0 meet), so
a map is the same bytes for any --threads and any tiling, and the error falls faster
than with independent random rays.

Why this: the shift of u2 is a rotation of a precomputed (cos, sin) pair
(`direction_table`), so a direction costs two square roots and no trigonometry, 10 ns
against 20 ns for Shirley and Chiu's concentric map (numba, this project's 2-core
machine). And an occluder's edge in any direction is estimated alike. A simulated wall
(64 rays, mean / p99 |error| over random distances): this sampler 0.0111 / 0.0395 with
the wall along an axis of the sampling basis, 0.0112 / 0.0393 at random orientations;
the concentric map with a Cranley-Patterson shift (before 7086b64) 0.0090 / 0.0318
along an axis but 0.0126 / 0.0468 at random orientations; the polar map with a
Cranley-Patterson shift of u1 too 0.0123 / 0.0430.

A direction below the hit triangle's plane (where the shading normal tilts from the
geometric one, so its hemisphere dips under the surface; for thickness, one that points
out of it) is left out of the sample's estimate, neither
open nor blocked: it would start inside the surface it leaves, and on a faceted convex
mesh with smooth normals counting it as blocked would darken what nothing occludes. The
estimate is then over the directions left (AO 1, the shading normal, thickness 0 where
none is). eps is the scene's `raycast.HighScene.eps`: 1e-5 of the largest coordinate
(at least 1e-5 object units), well above float32 rounding of the hit point.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ._numba import device, njit
from .barycentric import lerp3, unit3
from .embree import (
    lane_hit,
    lane_occluded,
    occluded_valid,
    set_direction,
    set_origin,
    trace_valid,
)
from .shading import encode_tangent, sample_frame


@device
def _splitmix(x):  # pragma: no cover
    """A 64-bit hash of the integer x (splitmix64's finaliser)."""
    z = np.uint64(x) + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


#: Samples per texel at most (`settings.SAMPLE_COUNTS`): a texel's directions are the
#: first MAX_SAMPLES * rays points of the sequence.
MAX_SAMPLES = 16


@functools.lru_cache(maxsize=8)
def sobol_points(n: int) -> np.ndarray:
    """(n, 2) float64: the first n points of the two-dimensional Sobol' sequence, in
    [0, 1)^2: the van der Corput sequence in base 2 (i's bits mirrored after the binary
    point) and Sobol's second dimension (generator: the Pascal matrix mod 2). A
    (0, 2)-sequence: every aligned block of 2^m points is a (0, m, 2)-net, so a sample's
    points (one block) and a texel's (the blocks of its samples together) are each
    stratified."""
    i = np.arange(n, dtype=np.uint64)
    u = np.zeros(n, np.uint64)
    w = np.zeros(n, np.uint64)
    v = np.uint64(1 << 31)
    for bit in range(32):
        on = (i >> np.uint64(bit)) & np.uint64(1) == 1
        u[on] |= np.uint64(1 << (31 - bit))
        w[on] ^= v
        v ^= v >> np.uint64(1)
    points = np.stack([u, w], axis=1).astype(np.float64) / 4294967296.0
    points.flags.writeable = False  # shared by every call (cached)
    return points


@functools.lru_cache(maxsize=8)
def direction_table(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The first n `sobol_points` (u1, u2) as a direction is made from them: (n,) uint32,
    u1's 32 bits (u1 = bits / 2^32, the squared disk radius), and (n, 2) float64, cos 2 pi
    u2 and sin 2 pi u2 (the azimuth's). Computed once, so the ray loop evaluates no
    trigonometry."""
    points = sobol_points(n)
    bits = (points[:, 0] * 4294967296.0).astype(np.uint32)
    azimuth = np.stack([np.cos(2.0 * math.pi * points[:, 1]),
                        np.sin(2.0 * math.pi * points[:, 1])], axis=1)
    bits.flags.writeable = False  # shared by every call (cached)
    azimuth.flags.writeable = False
    return bits, azimuth


@device
def onb(nx, ny, nz):  # pragma: no cover
    """Two unit vectors t, b completing the unit vector n to an orthonormal basis
    (Duff et al. 2017, branchless apart from the sign): 6 floats."""
    sign = 1.0 if nz >= 0.0 else -1.0
    c = -1.0 / (sign + nz)
    d = nx * ny * c
    return 1.0 + sign * nx * nx * c, sign * d, -sign * nx, d, sign + ny * ny * c, -ny


@device
def cosine_direction(bits, c, s, mask, cr, sr, t0, t1, t2, b0, b1, b2, nx, ny,
                     nz):  # pragma: no cover
    """The direction over the hemisphere around the unit vector n (basis t, b, n:
    `onb`) of the point (u1, u2) in [0, 1)^2 (a `direction_table` row: u1's bits, c =
    cos 2 pi u2, s = sin 2 pi u2) scrambled by the texel's `texel_scramble` (mask, cr =
    cos 2 pi r2, sr = sin 2 pi r2): u1's bits XOR mask (a digital shift), u2 + r2 mod 1
    (a Cranley-Patterson shift); then cosine-weighted: the polar map to the unit disk
    (radius sqrt(u1), azimuth 2 pi u2, which preserves area) lifted to the hemisphere
    (Malley's method: z = sqrt(1 - radius^2)). Shifting u2 by r2 mod 1 turns the azimuth
    by 2 pi r2, so it is a rotation of (c, s): no trigonometry per direction."""
    u = float(np.uint32(bits) ^ np.uint32(mask)) * (1.0 / 4294967296.0)
    radius = math.sqrt(u)
    z = math.sqrt(1.0 - u)
    x = radius * (c * cr - s * sr)
    y = radius * (s * cr + c * sr)
    return (x * t0 + y * b0 + z * nx, x * t1 + y * b1 + z * ny, x * t2 + y * b2 + z * nz)


@device
def texel_scramble(texel):  # pragma: no cover
    """How a texel's points are scrambled (`cosine_direction`), the same for all its
    samples, so their points stay one stratified set: from a hash of the texel's index
    in the whole map, a 32-bit mask for u1's digital shift and r2 in [0, 1) for u2's
    shift, as (mask, cos 2 pi r2, sin 2 pi r2)."""
    h = _splitmix(np.uint64(texel))
    mask = np.uint32(h >> np.uint64(32))
    r2 = float(h & np.uint64(0xFFFFFF)) / 16777216.0
    return mask, math.cos(2.0 * math.pi * r2), math.sin(2.0 * math.pi * r2)


@device
def hit_basis(hits, i, hf, u, v, high_normals, face_normals):  # pragma: no cover
    """Sample i's hit point p (hits[i]), the high-poly's unit shading normal n there
    (corner normals of face hf at Embree's (u, v)) and the face's unit geometric normal g
    turned to n's side: 9 floats."""
    px, py, pz = hits[i, 0], hits[i, 1], hits[i, 2]
    nx, ny, nz = unit3(lerp3(high_normals, hf, 1.0 - u - v, u, v))
    gx, gy, gz = unit3((face_normals[hf, 0], face_normals[hf, 1], face_normals[hf, 2]))
    if gx * nx + gy * ny + gz * nz < 0.0:
        gx, gy, gz = -gx, -gy, -gz
    return px, py, pz, nx, ny, nz, gx, gy, gz


@device
def _fill_packet(start, m, W, bits, azimuth, mask, cr, sr, side, nx, ny, nz, gx, gy, gz, tfar, rf,
                 ru, valid, lane_d, lane_below):  # pragma: no cover
    """Lanes 0..m-1 of a packet whose origins are set (`embree.set_origin`): the
    directions of points start..start+m-1 (`direction_table` rows) around side * n
    (side 1: out of the surface, -1: into it), reaching tfar; a direction on the wrong
    side of the triangle's plane (normal g) is marked in lane_below and switched off.
    lane_d holds the directions."""
    sx, sy, sz = side * nx, side * ny, side * nz
    t0, t1, t2, b0, b1, b2 = onb(sx, sy, sz)
    for j in range(W):
        valid[j] = 0
    for j in range(m):
        dx, dy, dz = cosine_direction(bits[start + j], azimuth[start + j, 0],
                                      azimuth[start + j, 1], mask, cr, sr, t0, t1, t2, b0,
                                      b1, b2, sx, sy, sz)
        lane_d[j, 0], lane_d[j, 1], lane_d[j, 2] = dx, dy, dz
        below = side * (dx * gx + dy * gy + dz * gz) <= 0.0
        lane_below[j] = below
        set_direction(rf, ru, W, j, dx, dy, dz, tfar)
        valid[j] = 0 if below else -1


@njit(cache=True, nogil=True)
def _secondary_kernel(hits, texel, sample, face, bary, hit_face, hit_u, hit_v, group,
                      handles, texel_base, high_normals, face_normals, frame_n, frame_t,
                      frame_s, frame_b, per_vertex_b, y_down, n_rays, ao_dist, thick_dist,
                      eps, want_ao, want_bo, want_bt, want_th, sum_ao, sum_bo, sum_bt, sum_th,
                      bits, azimuth, W, rf, ru, valid, args, lane_d,
                      lane_below):  # pragma: no cover
    """`shade_secondary`'s loop over the hit samples (hit_face >= 0 for each). A sum
    not wanted is a 1-element stand-in and never written."""
    want_occ = want_ao or want_bo or want_bt
    for i in range(hits.shape[0]):
        handle = handles[group[i]]
        px, py, pz, nx, ny, nz, gx, gy, gz = hit_basis(
            hits, i, hit_face[i], hit_u[i], hit_v[i], high_normals, face_normals)
        mask, cr, sr = texel_scramble(texel_base + texel[i])
        first = sample[i] * n_rays  # the sample's block of the texel's sequence
        k = texel[i]
        if want_occ:
            visible = 0
            used = 0
            bx = 0.0
            by = 0.0
            bz = 0.0
            set_origin(rf, ru, W, px + eps * gx, py + eps * gy, pz + eps * gz, 0.0)
            for start in range(0, n_rays, W):
                m = min(W, n_rays - start)
                _fill_packet(first + start, m, W, bits, azimuth, mask, cr, sr, 1.0, nx, ny,
                             nz, gx, gy, gz, ao_dist, rf, ru, valid, lane_d, lane_below)
                if handle != 0:  # an empty scene occludes nothing
                    occluded_valid(handle, W, rf, valid, args)
                for j in range(m):
                    if lane_below[j]:
                        continue
                    used += 1
                    if not lane_occluded(rf, W, j):
                        visible += 1
                        bx += lane_d[j, 0]
                        by += lane_d[j, 1]
                        bz += lane_d[j, 2]
            if want_ao:
                sum_ao[k] += visible / used if used else 1.0
            if visible == 0:
                bx, by, bz = nx, ny, nz
            else:
                bx, by, bz = unit3((bx, by, bz))
            if want_bo:
                sum_bo[k, 0] += bx
                sum_bo[k, 1] += by
                sum_bo[k, 2] += bz
            if want_bt:
                b1 = bary[i, 0]
                b2 = bary[i, 1]
                N0, N1, N2, T0, T1, T2, B0, B1, B2 = sample_frame(
                    frame_n, frame_t, frame_s, frame_b, face[i], 1.0 - b1 - b2, b1, b2,
                    per_vertex_b)
                t0, t1, t2 = encode_tangent(bx, by, bz, N0, N1, N2, T0, T1, T2, B0, B1,
                                            B2)
                sum_bt[k, 0] += t0
                sum_bt[k, 1] += -t1 if y_down else t1
                sum_bt[k, 2] += t2
        if want_th:
            total = 0.0
            used = 0
            set_origin(rf, ru, W, px - eps * gx, py - eps * gy, pz - eps * gz, 0.0)
            for start in range(0, n_rays, W):
                m = min(W, n_rays - start)
                _fill_packet(first + start, m, W, bits, azimuth, mask, cr, sr, -1.0, nx, ny,
                             nz, gx, gy, gz, thick_dist, rf, ru, valid, lane_d,
                             lane_below)
                if handle != 0:  # an empty scene: every ray reaches the cap
                    trace_valid(handle, W, rf, valid, args)
                for j in range(m):
                    if lane_below[j]:
                        continue
                    used += 1
                    prim, t, _, _ = lane_hit(rf, ru, W, j)
                    total += thick_dist if prim < 0 else min(float(t), thick_dist)
            sum_th[k] += total / (used * thick_dist) if used else 0.0


def shade_secondary(hits: np.ndarray, texel: np.ndarray, sample: np.ndarray,
                    face: np.ndarray, bary: np.ndarray, hit_face: np.ndarray,
                    hit_u: np.ndarray, hit_v: np.ndarray, group: np.ndarray,
                    handles: np.ndarray, texel_base: int, high_normals: np.ndarray,
                    face_normals: np.ndarray, frames, sums: dict[str, np.ndarray], *,
                    rays: int, ao_distance: float, thickness_distance: float, eps: float,
                    per_vertex_bitangent: bool, y_down: bool) -> None:
    """Cast the secondary rays of the hit samples and add their values into `sums`.

    hits (n, 3) float32 hit points minus the scenes' centre; texel (n,) the sample's
    texel in the tile, texel_base the tile's first texel in the whole map (row0 * W);
    sample (n,) its index in the texel; face, bary its low-poly triangle and (b1, b2);
    hit_face, hit_u, hit_v its primary hit (every one a hit); group (n,) the index into
    `handles` (int64 Embree scene handles) of the scene that occludes it. high_normals
    (F, 3, 3) per-corner, face_normals (F, 3) geometric normals of the high-poly.
    `frames` the low-poly's `frames.LowFrames`. `sums` maps `maps.kind.AO`,
    `BENT_OBJECT`, `BENT_TANGENT`, `THICKNESS` to the (n_tex[, 3]) float32 sums wanted.
    """
    from .embree import packet_buffers, packet_width
    from .maps.kind import AO, BENT_OBJECT, BENT_TANGENT, THICKNESS

    W = packet_width()
    rf, ru, valid, args = packet_buffers(W)[:4]
    d1 = np.zeros(1, np.float32)
    d3 = np.zeros((1, 3), np.float32)
    has_t = frames.tangent is not None
    _secondary_kernel(
        hits, texel, sample, face, bary, hit_face, hit_u, hit_v, group, handles,
        int(texel_base), high_normals, face_normals, frames.normal,
        frames.tangent if has_t else frames.normal,
        frames.sign if has_t else np.ascontiguousarray(frames.normal[:, :, :1]),
        frames.bitangent if has_t else frames.normal, per_vertex_bitangent, y_down,
        int(rays), float(ao_distance), float(thickness_distance), float(eps), AO in sums,
        BENT_OBJECT in sums, BENT_TANGENT in sums, THICKNESS in sums, sums.get(AO, d1),
        sums.get(BENT_OBJECT, d3), sums.get(BENT_TANGENT, d3),
        sums.get(THICKNESS, d1), *direction_table(int(rays) * MAX_SAMPLES), W, rf, ru,
        valid, args, np.zeros((W, 3)), np.zeros(W, np.bool_))
