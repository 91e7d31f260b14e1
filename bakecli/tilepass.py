"""tilepass.py: one compiled pass over a tile's samples: make each ray, trace it, shade it.

The staged path in tiles.py runs the stages one after another over whole arrays:
`raygen.make_rays` writes every ray of the tile, `raycast.HighScene.cast` copies them into
Embree packets and writes every hit back out, and `shading.accumulate_samples` reads
them all again. For an ordinary bake (one Embree scene, the front or first hit rule,
back faces not skipped, no debug maps) this pass does the same work sample by sample
with the same compiled functions (`raygen.sample_ray`, `embree.trace_rule`,
`shading.hit_normal`, `shading.tangent_of`), in the same order, so the maps are
bit-for-bit those of the staged path; only the ~100 bytes a ray of arrays between the
stages are gone, and each packet is shaded right after it is traced.

Samples are visited in `rasterize.ray_order`: 4 x 4-texel blocks, sample pass by
sample pass, so a 16-ray packet is one block's pass.
"""

from __future__ import annotations

import math

import numpy as np

from . import embree
from ._numba import njit, subroutine
from .embree import (
    lane_hit,
    monotonic_seconds,
    packet_buffers,
    set_ray,
    trace_rule,
)
from .rasterize import RAY_BLOCK
from .raygen import sample_ray
from .shading import (
    add_hit_attributes,
    add_texture_color,
    hit_normal,
    shade_arguments,
    tangent_of,
)


def bake_tile(face_img: np.ndarray, bary_img: np.ndarray, scene, frames, front: float,
              rear: float, high_normals: np.ndarray, sums: dict[str, np.ndarray],
              count: np.ndarray, covered: np.ndarray, *, per_vertex_bitangent: bool,
              y_down: bool, rule: int = 0, attr_table: np.ndarray | None = None,
              attr_sums: np.ndarray | None = None, textures=None) -> dict[str, float]:
    """Ray, trace and shade every covered sample of one rasterised tile, in place.

    face_img (S, rows, W) int32 and bary_img (S, rows, W, 2) float32 as
    `rasterize.rasterize_tile` returns them; `scene` a `raycast.HighScene` traced
    directly (`scene.direct` is not None); `frames` the low-poly's `frames.LowFrames`.
    `sums`, `count` (rows * W,) int32 and `covered` (rows * W,) bool are filled as the
    staged path fills them; `rule` is embree.RULE_FIRST or RULE_FRONT; attr_table
    (Fh, 3, C) and attr_sums (rows * W, C) float32 the hit attributes' table and scratch
    sums (hitattrs.py; None: none); textures the high-poly's (`hightextures.py`; None:
    none). Returns {"rays",
    "misses", "height_min", "height_max", "ray_seconds", "backfaces", "started_inside"}:
    ray_seconds is the time spent inside Embree (this thread), backfaces the hits on
    back faces, started_inside the rays that met a back face first.
    """
    direct = scene.direct
    has_cage = frames.cage is not None
    W = embree.packet_width()
    # rays, misses, height min/max, seconds, back-face hits, rays started inside
    out = np.array([0.0, 0.0, math.inf, -math.inf, 0.0, 0.0, 0.0])
    _tile_kernel(
        face_img, bary_img, RAY_BLOCK, W, direct.handle, rule, np.float32(scene.eps),
        scene.face_ids, scene.identity_ids, frames.position, frames.ray_normal,
        frames.cage if has_cage else frames.position, has_cage, float(front), float(rear),
        np.asarray(scene.center, np.float64), covered, out, *packet_buffers(W),
        *_lane_buffers(W),
        *shade_arguments(high_normals, frames.normal, frames.tangent, frames.sign,
                         frames.bitangent, sums, count, per_vertex_bitangent, y_down,
                         attr_table, attr_sums, textures))
    return {"rays": int(out[0]), "misses": int(out[1]), "height_min": float(out[2]),
            "height_max": float(out[3]), "ray_seconds": float(out[4]),
            "backfaces": int(out[5]), "started_inside": int(out[6])}


def _lane_buffers(W: int) -> tuple[np.ndarray, ...]:
    """What each lane's sample needs once its ray has been traced (texel, face,
    barycentrics, surface distance) and the clock's two words, allocated here and not in
    `_tile_kernel` (see `embree.packet_buffers`)."""
    return (np.zeros(W, np.int64), np.zeros(W, np.int64), np.zeros(W, np.float32),
            np.zeros(W, np.float32), np.zeros(W, np.float32), np.zeros(2, np.int64))


@njit(cache=True, nogil=True)
def _tile_kernel(face_img, bary_img, block, W, handle, rule, eps, face_ids, identity, position,
                 ray_normal, cage, has_cage, front, rear, center, covered, stats,
                 rf, ru, valid, args, lane_tmax, kept_words, kept,
                 lane_back, lane_texel, lane_face, lane_b1, lane_b2, lane_surface, clock,
                 high_normals, frame_n, frame_t, frame_s, frame_b, want_obj, want_tan,
                 want_h, per_vertex_b, y_down, sum_obj, sum_tan, sum_h,
                 count, attr_table, want_attr, sum_attr, tex, want_color, want_nmap,
                 sum_color):  # pragma: no cover
    """`bake_tile`'s loop; `stats` (its `out`) starts as rays 0, misses 0, height min
    +inf, max -inf, seconds 0, back faces 0, started inside 0 and is summed into."""
    n_s, n_r, n_c = face_img.shape
    j = 0
    for br in range(0, n_r, block):
        for bc in range(0, n_c, block):
            for s in range(n_s):
                for r in range(br, min(br + block, n_r)):
                    for c in range(bc, min(bc + block, n_c)):
                        f = face_img[s, r, c]
                        if f < 0:
                            continue
                        k = r * n_c + c
                        covered[k] = True
                        b1 = bary_img[s, r, c, 0]
                        b2 = bary_img[s, r, c, 1]
                        ox, oy, oz, dx, dy, dz, tmax, surface = sample_ray(
                            f, b1, b2, position, ray_normal, cage, has_cage, front, rear,
                            center)
                        set_ray(rf, ru, valid, W, j, ox, oy, oz, dx, dy, dz, 0.0, tmax)
                        lane_tmax[j] = tmax
                        lane_texel[j] = k
                        lane_face[j] = f
                        lane_b1[j] = b1
                        lane_b2[j] = b2
                        lane_surface[j] = surface
                        j += 1
                        if j == W:
                            _trace_and_shade(
                                j, handle, W, rf, ru, valid, args, rule, eps, lane_tmax,
                                kept_words, kept, lane_back, clock, stats,
                                face_ids, identity, lane_texel, lane_face, lane_b1,
                                lane_b2, lane_surface, high_normals, frame_n, frame_t,
                                frame_s, frame_b, want_obj, want_tan, want_h,
                                per_vertex_b, y_down, sum_obj, sum_tan, sum_h, count,
                                attr_table, want_attr, sum_attr, tex, want_color,
                                want_nmap, sum_color)
                            j = 0
    if j > 0:  # j + 0: for j itself numba also compiles a copy of _trace_and_shade for
        # the literal type of `j = 0` (Literal[int](0)), +1.2-2.9 s of first compile
        _trace_and_shade(j + 0, handle, W, rf, ru, valid, args, rule, eps, lane_tmax,
                         kept_words, kept, lane_back, clock, stats, face_ids,
                         identity, lane_texel, lane_face, lane_b1, lane_b2, lane_surface,
                         high_normals, frame_n, frame_t, frame_s, frame_b, want_obj,
                         want_tan, want_h, per_vertex_b, y_down, sum_obj, sum_tan, sum_h,
                         count, attr_table, want_attr, sum_attr, tex, want_color, want_nmap,
                         sum_color)


@subroutine
def _trace_and_shade(m, handle, W, rf, ru, valid, args, rule, eps, lane_tmax, kept_words,
                     kept, lane_back, clock, stats, face_ids, identity,
                     lane_texel, lane_face, lane_b1, lane_b2, lane_surface, high_normals,
                     frame_n, frame_t, frame_s, frame_b, want_obj, want_tan, want_h,
                     per_vertex_b, y_down, sum_obj, sum_tan, sum_h,
                     count, attr_table, want_attr, sum_attr, tex, want_color, want_nmap,
                     sum_color):  # pragma: no cover
    """Trace the packet's first m lanes under the hit rule and shade their hits into the
    sums (the staged path's `shading._shade_kernel`, lane by lane), the hit attributes
    too (`shading.add_hit_attributes`)."""
    t0 = monotonic_seconds(clock)
    stats[6] += trace_rule(handle, W, m, rf, ru, valid, args, rule, eps, lane_tmax,
                           kept_words, kept, lane_back)
    stats[4] += monotonic_seconds(clock) - t0
    stats[0] += m
    for j in range(m):
        prim, t, u, v = lane_hit(rf, ru, W, j)
        if prim < 0:
            stats[1] += 1
            continue
        if lane_back[j]:
            stats[5] += 1
        hf = prim if identity else face_ids[prim]
        height = lane_surface[j] - t
        stats[2] = min(stats[2], height)
        stats[3] = max(stats[3], height)
        k = lane_texel[j]
        count[k] += 1
        if want_h:
            sum_h[k] += height
        if want_attr:
            add_hit_attributes(sum_attr, k, attr_table, hf, u, v)
        if want_color:
            add_texture_color(sum_color, k, tex, hf, u, v)
        if not (want_obj or want_tan):
            continue
        n0, n1, n2 = hit_normal(tex, hf, u, v, high_normals, want_nmap)
        t0, t1, t2 = tangent_of(n0, n1, n2, lane_face[j], lane_b1[j], lane_b2[j], frame_n,
                                frame_t, frame_s, frame_b, per_vertex_b, y_down)
        # the sums as shading._shade_kernel adds them, written out again on purpose: as a
        # device function (writes inside branches) numba reference-counted its arrays,
        # +6 ns a sample; calling _shade_kernel on each packet's lanes cost +40 ns a ray
        if want_obj:
            sum_obj[k, 0] += n0
            sum_obj[k, 1] += n1
            sum_obj[k, 2] += n2
        if want_tan:
            sum_tan[k, 0] += t0
            sum_tan[k, 1] += t1
            sum_tan[k, 2] += t2
