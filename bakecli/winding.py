"""winding.py: the high-poly's scenes for a bake, with its winding checked (and, where a
map kind casts secondary rays, the scenes that occlude them).

Some exporters write a high-poly whose faces all wind inward. Baked as it is, the front
rule would keep those back faces everywhere; with its winding reversed it bakes like an
outward one. So under --hit front, before the bake, one probe ray per texel of a
WINDING_PROBE-square map is traced through the tile stage's entry (`tiles.Tracer`, the
same path and kernel the bake's tiles use, nothing shaded), and when more than
INSIDE_OUT_FRACTION of the probe rays that hit found no front face in reach, the
high-poly's scenes are built again with every face reversed (`prepare_high`).
"""

from __future__ import annotations

import logging
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from .frames import LowFrames
from .mesh.meshio import MeshArrays
from .normals import face_normals
from .plan import BakePlan
from .rasterize import TriangleIndex, rasterize_tile, sample_offsets, uv_to_texel
from .scenes import (
    HighPoly,
    build_quality,
    build_scenes,
    high_corner_normals,
    occluder_scenes,
)
from .tiles import Tracer, make_tracer

log = logging.getLogger("bakecli")

#: Texels per side of the map whose centre rays test the high-poly's winding.
WINDING_PROBE = 64
#: Above this fraction of probe hits on back faces the high-poly counts as inside-out.
INSIDE_OUT_FRACTION = 0.5
#: The probe shades nothing: a stand-in for the high-poly's per-corner normals.
_NO_NORMALS = np.zeros((1, 3, 3), np.float32)


def prepare_high(low: MeshArrays, high: MeshArrays, frames: LowFrames, plan: BakePlan
                 ) -> HighPoly:
    """The scenes of `high` for rays from `low` (`scenes.build_scenes`); under --hit
    front, with the winding reversed when the probe finds it inside-out (`inside_out`)."""
    quality = build_quality(plan.size, plan.samples, plan.rays_per_sample)
    groups = plan.tracing.groups
    # the corner normals meanwhile, off this thread: Embree's build (a ctypes call) and
    # the normals' compiled kernels both run without the GIL
    with ThreadPoolExecutor(1) as pool:
        normals = pool.submit(high_corner_normals, high)
        scenes, face_scene = build_scenes(low, high, groups, quality)
        corner_normals = normals.result()
    reversed_winding = False
    if plan.tracing.hit == "front":
        # the bake's path (fused or staged), tracing under the plain front rule: back
        # faces met, not skipped (--ignore-backfaces), and no --debug-rays records
        bake_path = make_tracer(frames, scenes, face_scene, _NO_NORMALS, plan.reach,
                                plan.tracing, plan.frame)
        probe = replace(bake_path, tracing=replace(plan.tracing, ignore_backfaces=False,
                                                   debug_rays=False))
        if inside_out(low, probe, high.path):
            high = replace(high, faces=np.ascontiguousarray(high.faces[:, ::-1]))
            scenes, face_scene = build_scenes(low, high, groups, quality)
            corner_normals = high_corner_normals(high)
            reversed_winding = True
    side = HighPoly(high, scenes, face_scene, corner_normals, reversed_winding)
    if plan.secondary.wanted:
        side.occluders = occluder_scenes(low, high, scenes, plan.secondary.occluders,
                                         quality)
        side.face_normals = face_normals(high.positions, high.faces, np.float32)
    return side


def inside_out(low: MeshArrays, tracer: Tracer, high_path: str = "") -> bool:
    """True (with a warning) when most of the high-poly's faces wind inward: of one ray
    per texel of a WINDING_PROBE-square map of `low`'s UVs, traced by `tracer` (under
    the front rule, nothing shaded), more than INSIDE_OUT_FRACTION of those that hit
    found no front face in reach (they met a back face, passed it, and met no front
    face). A back-facing layer with the real surface behind it is not inside-out (its
    rays go on to that surface), nor are a few inward faces (one flipped shell: the
    front rule keeps their first hits).

    The tracer is the bake's (`tiles.make_tracer`): on the fused pass the probe's rays
    go through its compiled kernel, not through the staged path's (raygen,
    `embree._intersect_loop`), which such a bake would otherwise compile for these rays
    alone (2.4-3.3 s of a first bake). Either path gives the same counts."""
    size = (WINDING_PROBE, WINDING_PROBE)
    index = TriangleIndex(uv_to_texel(low.uvs[low.faces], size), size)
    face_img, bary_img, _ = rasterize_tile(index, 0, size[1], sample_offsets(1))
    n_tex = size[0] * size[1]
    res = tracer.trace(face_img, bary_img, {}, np.zeros(n_tex, np.int32),
                       np.zeros(n_tex, bool))
    return _report_inside_out(res["rays"] - res["misses"], res["backfaces"], high_path)


def _report_inside_out(hits: int, back: int, high_path: str) -> bool:
    """`inside_out`'s verdict (and warning) from the probe's hits and back-face hits."""
    if not hits or back <= INSIDE_OUT_FRACTION * hits:
        return False
    log.warning("%s: %.0f%% of probe rays find only back faces: the high-poly's faces "
                "wind inward (an inside-out export); baking it with the winding reversed "
                "(export it with outward normals to silence this)",
                high_path or "high-poly", 100 * back / hits)
    return True
