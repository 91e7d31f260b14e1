"""scenes.py: the high-poly side of the bake: one Embree scene per bake group, built with
the BVH quality the bake's ray count pays for, and its per-corner normals (`HighPoly`).

Casting is raycast.py's (`HighScene`); this module decides what goes into the scenes.
Whether the high-poly winds inward is winding.py's, which traces a probe through the
tile stage and builds the scenes again, reversed, when it does.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .groups import faces_of_parts, match_groups
from .mesh.meshio import MeshArrays
from .normals import face_corner_normals, faces_with_area, vertex_normals
from .raycast import HighScene, scene_center

log = logging.getLogger("bakecli")


@dataclass
class HighPoly:
    """The high-poly as the tiles trace and shade it.

    mesh : the high-poly as baked (its faces reversed when `winding_reversed`).
    scenes : one `raycast.HighScene` per bake group, all shifted by one centre.
    face_scene : (F_low,) int32, the scene of each low-poly face's rays.
    normals : (F, 3, 3) float32 per-corner normals (`high_corner_normals`).
    winding_reversed : the high-poly was inside-out and is baked reversed
        (`winding.inside_out`).
    occluders : the scene that occludes the secondary rays of each bake group's samples
        (`occluder_scenes`), or None when no map kind casts them.
    face_normals : with them, (F, 3) float32 geometric normals of the high-poly's faces
        (counter-clockwise, not normalised), or None.
    """

    mesh: MeshArrays
    scenes: list
    face_scene: np.ndarray
    normals: np.ndarray
    winding_reversed: bool
    occluders: list | None = None
    face_normals: np.ndarray | None = None


def build_scenes(low: MeshArrays, high: MeshArrays, groups: bool,
                 quality: Callable[[int], str]) -> tuple[list, np.ndarray]:
    """One Embree scene per bake group (all the high-poly in one unless `groups`);
    (scenes, low face -> scene index). `quality(n_triangles)` is a scene's BVH build
    quality (`build_quality`). All scenes share one shift (the high-poly's bounding-box
    centre), so rays are made once."""
    center = scene_center(high.positions)
    if groups:
        parts = match_groups(low.part_names, high.part_names)
    else:
        parts = [(list(range(len(low.part_names))), list(range(len(high.part_names))))]
    face_scene = np.zeros(len(low.faces), np.int32)
    scenes = []
    # a high-poly face of exactly zero area (float64) has no surface and no normal to
    # bake; leave it out, or Embree's float32 copy of it could still be hit by rounding
    has_area = faces_with_area(high.positions, high.faces)
    for g, (low_parts, high_parts) in enumerate(parts):
        face_scene[faces_of_parts(low.face_part, low_parts)] = g
        hsel = np.flatnonzero(faces_of_parts(high.face_part, high_parts) & has_area)
        scenes.append(HighScene(high.positions, high.faces[hsel], face_ids=hsel,
                                center=center, quality=quality(len(hsel))))
    if len(parts) > 1:
        log.info("bake groups: %d", len(parts))
    return scenes, face_scene


def occluder_scenes(low: MeshArrays, high: MeshArrays, scenes: list, which: str,
                    quality: Callable[[int], str]) -> list:
    """The scene that occludes each bake group's secondary rays: the group's own
    (`which` "group": its samples see the parts their normals are baked from), or one
    scene of the whole high-poly for every group ("all"; the groups' scene itself when
    there is one holding every face). Raises `BakeFailed` where Embree cannot be called
    directly (secondary rays are traced by compiled loops only)."""
    from .errors import BakeFailed

    if which == "all" and (len(scenes) > 1 or scenes[0].n_faces != int(
            faces_with_area(high.positions, high.faces).sum())):
        whole, _ = build_scenes(low, high, False, quality)
        scenes = whole * len(scenes)
    if any(s.direct is None for s in scenes if s.n_faces):
        raise BakeFailed("ao, bent normal and thickness maps need the Embree library "
                         "bundled with embreex, which was not found")
    return scenes


#: Rays per high-poly triangle above which Embree's high-quality BVH build pays off.
HIGH_QUALITY_RAYS_PER_TRIANGLE = 16


def build_quality(size: tuple[int, int], samples: int, rays_per_sample: int = 1
                  ) -> Callable[[int], str]:
    """quality(n_triangles) -> the Embree build quality of a scene of a bake of `size`
    (width, height) texels, `samples` per texel and `rays_per_sample` rays each (1, plus
    the secondary rays): "high" (a better tree, slower to build) when the bake casts
    many rays per triangle, else "medium". Rays are estimated as half the map's samples
    (a typical UV coverage) times the rays per sample."""
    w, h = size
    rays = 0.5 * w * h * samples * rays_per_sample

    def quality(n_triangles: int) -> str:
        return ("high" if rays >= HIGH_QUALITY_RAYS_PER_TRIANGLE * max(1, n_triangles)
                else "medium")

    return quality


def high_corner_normals(high: MeshArrays) -> np.ndarray:
    """(F, 3, 3) float32 high-poly normals per corner: the file's, else smooth ones, each
    facing its face's side (`normals.face_corner_normals`): a corner whose normal is zero
    (a vertex only degenerate or needle faces touch, or a zero normal in the file) or
    points behind its face (a fold of opposite faces) takes the face's geometric normal,
    so a ray that hits the face always bakes a unit normal."""
    return face_corner_normals(high.positions, high.faces,
                               vertex_normals(high.positions, high.faces, high.normals))
