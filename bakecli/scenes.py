"""scenes.py: the high-poly side of the bake: one Embree scene per bake group, built with
the BVH quality the bake's ray count pays for, the high-poly's winding checked (an
inside-out export is baked reversed), and its per-corner normals.

Casting is raycast.py's (`HighScene`); this module decides what goes into the scenes.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from . import tiles
from .frames import LowFrames
from .groups import faces_of_parts, match_groups
from .mesh.meshio import MeshArrays
from .normals import face_corner_normals, faces_with_area, vertex_normals
from .rasterize import TriangleIndex, rasterize_tile, sample_offsets, uv_to_texel
from .raycast import RULES, HighScene, scene_center
from .settings import BakeSettings

log = logging.getLogger("bakecli")


@dataclass
class HighPoly:
    """The high-poly as the tiles trace and shade it.

    mesh : the high-poly as baked (its faces reversed when `winding_reversed`).
    scenes : one `raycast.HighScene` per bake group, all shifted by one centre.
    face_scene : (F_low,) int32, the scene of each low-poly face's rays.
    normals : (F, 3, 3) float32 per-corner normals (`high_corner_normals`).
    winding_reversed : the high-poly was inside-out and is baked reversed (`inside_out`).
    """

    mesh: MeshArrays
    scenes: list
    face_scene: np.ndarray
    normals: np.ndarray
    winding_reversed: bool


def prepare_high(low: MeshArrays, high: MeshArrays, frames: LowFrames, front: float,
                 rear: float, settings: BakeSettings) -> HighPoly:
    """The scenes of `high` for rays from `low` (`build_scenes`); under --hit front, with
    the winding reversed when the probe finds it inside-out (`inside_out`)."""
    scenes, face_scene = build_scenes(low, high, settings)
    reversed_winding = False
    fused = tiles.FUSED_PASS and tiles.fused_pass_applies(scenes, settings)
    if settings.hit == "front" and inside_out(low, frames, scenes, face_scene, front, rear,
                                              high.path, fused=fused):
        high = replace(high, faces=np.ascontiguousarray(high.faces[:, ::-1]))
        scenes, face_scene = build_scenes(low, high, settings)
        reversed_winding = True
    return HighPoly(high, scenes, face_scene, high_corner_normals(high), reversed_winding)


def build_scenes(low: MeshArrays, high: MeshArrays, settings: BakeSettings
                  ) -> tuple[list, np.ndarray]:
    """One Embree scene per bake group; (scenes, low face -> scene index). All scenes
    share one shift (the high-poly's bounding-box centre), so rays are made once."""
    center = scene_center(high.positions)
    if settings.groups:
        groups = match_groups(low.part_names, high.part_names)
    else:
        groups = [(list(range(len(low.part_names))), list(range(len(high.part_names))))]
    face_scene = np.zeros(len(low.faces), np.int32)
    scenes = []
    # a high-poly face of exactly zero area (float64) has no surface and no normal to
    # bake; leave it out, or Embree's float32 copy of it could still be hit by rounding
    has_area = faces_with_area(high.positions, high.faces)
    for g, (low_parts, high_parts) in enumerate(groups):
        face_scene[faces_of_parts(low.face_part, low_parts)] = g
        hsel = np.flatnonzero(faces_of_parts(high.face_part, high_parts) & has_area)
        scenes.append(HighScene(high.positions, high.faces[hsel], face_ids=hsel,
                                center=center, quality=build_quality(settings, len(hsel))))
    if len(groups) > 1:
        log.info("bake groups: %d", len(groups))
    return scenes, face_scene


#: Texels per side of the map whose centre rays test the high-poly's winding.
WINDING_PROBE = 64
#: Above this fraction of probe hits on back faces the high-poly counts as inside-out.
INSIDE_OUT_FRACTION = 0.5


def inside_out(low: MeshArrays, frames: LowFrames, scenes: list, face_scene: np.ndarray,
               front: float, rear: float, high_path: str = "", *, fused: bool = False
               ) -> bool:
    """True (with a warning) when most of the high-poly's faces wind inward, as some
    exporters write them: of one ray per texel of a WINDING_PROBE-square map, traced
    under the front rule, more than INSIDE_OUT_FRACTION of those that hit found no front
    face in reach (they met a back face, passed it, and met no front face). Such a
    high-poly, baked as it is, would keep those back faces everywhere: with its winding
    reversed it bakes like an outward one. A back-facing layer with the real surface
    behind it is not inside-out (its rays go on to that surface), nor are a few inward
    faces (one flipped shell: the front rule keeps their first hits).

    fused: the bake's tiles run the fused pass (`tiles.fused_pass_applies`: one scene), so
    the probe's rays go through its compiled kernel too (`tilepass.bake_tile`, nothing
    shaded) and not through the staged path's (raygen, `embree._intersect_loop`), which
    such a bake would otherwise compile for these rays alone (2.4-3.3 s of a first
    bake). The same rays and hits, so the same counts."""
    from .raygen import make_rays

    size = (WINDING_PROBE, WINDING_PROBE)
    index = TriangleIndex(uv_to_texel(low.uvs[low.faces], size), size)
    face_img, bary_img, _ = rasterize_tile(index, 0, size[1], sample_offsets(1))
    if fused:
        from .tilepass import bake_tile

        n_tex = size[0] * size[1]
        res = bake_tile(face_img, bary_img, scenes[0], frames, front, rear,
                        np.zeros((1, 3, 3), np.float32), {}, np.zeros(n_tex, np.int32),
                        np.zeros(n_tex, bool), per_vertex_bitangent=False, y_down=False,
                        rule=RULES["front"])
        return _report_inside_out(res["rays"] - res["misses"], res["backfaces"], high_path)
    flat = face_img.reshape(-1)
    sidx = np.flatnonzero(flat >= 0)
    face, bary = flat[sidx], bary_img.reshape(-1, 2)[sidx]
    origins, dirs, tmax, _ = make_rays(face, bary, frames.position, frames.ray_normal,
                                       frames.cage, front, rear, scenes[0].center)
    group = face_scene[face]
    hits = back = 0
    for g, scene in enumerate(scenes):
        sel = np.flatnonzero(group == g)
        h = scene.cast(origins[sel], dirs[sel], tmax[sel], centered=True, rule="front")
        hits += int(np.count_nonzero(h.face >= 0))
        back += int(np.count_nonzero(h.backface))
    return _report_inside_out(hits, back, high_path)


def _report_inside_out(hits: int, back: int, high_path: str) -> bool:
    """`inside_out`'s verdict (and warning) from the probe's hits and back-face hits."""
    if not hits or back <= INSIDE_OUT_FRACTION * hits:
        return False
    log.warning("%s: %.0f%% of probe rays find only back faces: the high-poly's faces "
                "wind inward (an inside-out export); baking it with the winding reversed "
                "(export it with outward normals to silence this)",
                high_path or "high-poly", 100 * back / hits)
    return True


#: Rays per high-poly triangle above which Embree's high-quality BVH build pays off.
HIGH_QUALITY_RAYS_PER_TRIANGLE = 16


def build_quality(settings: BakeSettings, n_triangles: int) -> str:
    """Embree build quality for a bake: "high" (a better tree, slower to build) when the
    bake casts many rays per triangle, else "medium". Rays are estimated as half the
    map's samples (a typical UV coverage)."""
    w, h = settings.size
    rays = 0.5 * w * h * settings.samples
    return "high" if rays >= HIGH_QUALITY_RAYS_PER_TRIANGLE * max(1, n_triangles) else "medium"


def high_corner_normals(high: MeshArrays) -> np.ndarray:
    """(F, 3, 3) float32 high-poly normals per corner: the file's, else smooth ones, each
    facing its face's side (`normals.face_corner_normals`): a corner whose normal is zero
    (a vertex only degenerate or needle faces touch, or a zero normal in the file) or
    points behind its face (a fold of opposite faces) takes the face's geometric normal,
    so a ray that hits the face always bakes a unit normal."""
    return face_corner_normals(high.positions, high.faces,
                               vertex_normals(high.positions, high.faces, high.normals))
