"""frames.py: the low-poly's per-corner frames, built once, and the frame at a sample.

One place builds what a sample on the low-poly interpolates: where its ray starts and
goes, and the MikkTSpace frame a tangent-space map is baked in, decoded in and converted
with. The bake (pipeline.py), `bakecli preview`, `bakecli convert` and the exported
low-poly (``<low>_tangents.glb``) all use `low_frames`, so they can never disagree.

Conventions
-----------
- Shading normals: the file's vertex normals, renormalised; a mesh without normals gets
  angle-weighted smooth normals welded across split vertices (`normals.smooth_normals`).
- Ray normals: rays run along minus these (`normals.ray_normals`, --ray-normals).
- Per corner (face f, corner k): N the shading normal, T the MikkTSpace unit tangent and
  s = +1 or -1 its bitangent sign (`tangents.corner_tangents`, with sliver triangles
  repaired: `_repair_tangents`), and the per-vertex bitangent s * cross(N, T).
- Per sample at barycentric (b1, b2) of face f: N and T interpolated and *not*
  renormalised; B = sign(s) * cross(N, T) with the interpolated sign (``per-pixel``, the
  MikkTSpace default), or the interpolated per-vertex bitangent (``per-vertex``, what
  shaders that build B in the vertex stage see). `LowFrames.frame_at` gives it for
  arrays of samples; the compiled kernels build the same frame with
  `shading.sample_frame` (tests/test_convert.py checks that the two agree).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import InputError
from .mesh.meshio import MeshArrays
from .normals import normalize, vertex_normals
from .normals import ray_normals as ray_normals_of
from .shading import bitangents, interpolate

__all__ = ["LowFrames", "corner_frames", "corner_tangent_signs", "low_frames",
           "shading_normals", "vertex_tangents", "with_normals"]


@dataclass
class LowFrames:
    """Per-corner float32 arrays of the low-poly, (F, 3, C): what each sample interpolates.

    position : (F, 3, 3) corner positions, object units.
    normal : (F, 3, 3) shading normal N (the tangent frame's N).
    ray_normal : (F, 3, 3) the direction rays are cast against (negated).
    cage : (F, 3, 3) the cage's corner positions, or None (the automatic cage).
    tangent : (F, 3, 3) unit MikkTSpace tangent T, in N's plane, along +u; None when the
        frames were built without tangents.
    sign : (F, 3, 1) bitangent sign, +1 or -1 (-1 on mirrored UVs), or None.
    bitangent : (F, 3, 3) per-vertex bitangent sign * cross(N, T), or None.
    """

    position: np.ndarray
    normal: np.ndarray
    ray_normal: np.ndarray
    cage: np.ndarray | None = None
    tangent: np.ndarray | None = None
    sign: np.ndarray | None = None
    bitangent: np.ndarray | None = None

    def frame_at(self, face: np.ndarray, bary: np.ndarray, bitangent: str = "per-pixel"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tangent frame at samples (face, bary): (N, T, B), each (n, 3) float32.

        face : (n,) int face index; bary : (n, 2) weights (b1, b2) of corners 1 and 2.
        N and T are interpolated and not renormalised. `bitangent` "per-pixel":
        B = sign * cross(N, T) with the sign of the interpolated corner signs;
        "per-vertex": B is the interpolated corner bitangent.
        """
        if self.tangent is None:
            raise ValueError("these frames were built without tangents")
        N = interpolate(self.normal, face, bary)
        T = interpolate(self.tangent, face, bary)
        if bitangent == "per-vertex":
            B = interpolate(self.bitangent, face, bary)
        elif bitangent == "per-pixel":
            s = interpolate(self.sign, face, bary)[:, 0]
            B = bitangents(N, T, np.where(s < 0, -1.0, 1.0).astype(np.float32))
        else:
            raise ValueError(f"bitangent must be per-pixel or per-vertex, got {bitangent!r}")
        return N, T, B.astype(np.float32, copy=False)


def shading_normals(mesh: MeshArrays) -> np.ndarray:
    """(V, 3) float64 unit shading normals: the file's, else smooth welded ones."""
    return vertex_normals(mesh.positions, mesh.faces, mesh.normals)


def with_normals(mesh: MeshArrays) -> MeshArrays:
    """`mesh`, or a copy with its smooth shading normals when it has none (the caller's
    mesh is not changed), so that what is written of the baked low-poly
    (<low>_unwrapped.obj, the tangents glb) and `bakecli convert` use the normals the
    bake used."""
    if mesh.normals is not None:
        return mesh
    return replace(mesh, normals=vertex_normals(mesh.positions, mesh.faces))


def low_frames(mesh: MeshArrays, *, cage: MeshArrays | None = None,
               ray_normals: str = "mesh", tangents: bool = True,
               basis: str = "mikktspace", threads: int | None = None) -> LowFrames:
    """The per-corner frames of `mesh`, the low-poly as baked (same faces, same corner
    order).

    Parameters
    ----------
    cage : a mesh with the low-poly's topology (--cage): its positions per corner;
        `InputError` naming the cage when the topology differs.
    ray_normals : --ray-normals: "mesh", "averaged" or "hybrid".
    tangents : build the MikkTSpace frames (needs UVs: `InputError` without them).
    basis : "mikktspace" or "mikktspace-blender" (`tangents.corner_tangents`).
    threads : MikkTSpace's worker threads (`tangents.corner_tangents`); None = all cores.
    """
    normals = shading_normals(mesh)
    ray_n = ray_normals_of(mesh.positions, mesh.uvs, normals, ray_normals)
    f = mesh.faces
    frames = LowFrames(
        position=mesh.positions[f].astype(np.float32),
        normal=np.ascontiguousarray(normals[f], np.float32),
        ray_normal=ray_n[f].astype(np.float32),
    )
    if cage is not None:
        if cage.positions.shape != mesh.positions.shape or not np.array_equal(
                cage.faces, mesh.faces):
            raise InputError(
                f"cage must have the low-poly's topology ({len(mesh.positions)} vertices, "
                f"{len(mesh.faces)} faces in the same order); it has {len(cage.positions)} "
                f"vertices and {len(cage.faces)} faces", cage.path or None)
        frames.cage = cage.positions[f].astype(np.float32)
    if tangents:
        frames.tangent, frames.sign, frames.bitangent = corner_frames(
            mesh, frames.normal, basis, threads)
    return frames


def corner_frames(mesh: MeshArrays, n: np.ndarray, basis: str, threads: int | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tangent, sign, bitangent) of every corner of `mesh`, for its (F, 3, 3) float32
    corner normals `n`: `corner_tangent_signs` and B = sign * cross(N, T) per corner;
    the low-poly's frames."""
    tangent, sign = corner_tangent_signs(mesh, n, basis, threads)
    bitangent = (np.cross(n, tangent) * sign).astype(np.float32)
    return tangent, sign, bitangent


def corner_tangent_signs(mesh: MeshArrays, n: np.ndarray, basis: str,
                         threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3, 3) tangent and (F, 3, 1) sign, float32, of every corner of `mesh` for its
    (F, 3, 3) float32 corner normals `n`: MikkTSpace tangents (`tangents.corner_tangents`,
    on `threads` worker threads, None = all cores) with sliver triangles repaired
    (`_repair_tangents`); the low-poly's frames, and the high-poly's for its normal map
    (hightextures.py). Positions and UVs are gathered per corner in float32, the
    precision MikkTSpace computes in (the same values as gathering float64 first)."""
    if mesh.uvs is None:
        raise InputError("low-poly has no UVs: a tangent frame needs them",
                         mesh.path or None)
    from .tangents import corner_tangents

    f = mesh.faces
    positions = np.take(mesh.positions.astype(np.float32), f, axis=0)
    uvs = np.take(mesh.uvs.astype(np.float32), f, axis=0)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # repaired below
        t, s = corner_tangents(positions, n, uvs, basis=basis, threads=threads)
    tangent = _repair_tangents(np.ascontiguousarray(t, np.float32), n)
    return tangent, np.ascontiguousarray(s, np.float32)[..., None]


def _repair_tangents(tangent: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Replace NaN or zero corner tangents with a unit vector perpendicular to N.

    MikkTSpace works in float32: on a sliver triangle (near-zero 3D area, real UV area)
    a squared length can underflow and its normalisation yields inf/NaN, and a corner it
    cannot orient gets a zero tangent. Such a triangle has no meaningful u direction, so
    any frame is as good as another, but it must be a frame: a NaN would reach the map
    and a zero tangent would encode every normal as (0, 0, 0). The fallback is the
    coordinate axis least aligned with N, made perpendicular to it (deterministic).
    """
    t = tangent.reshape(-1, 3)
    length = np.sqrt(np.einsum("ij,ij->i", t, t))
    bad = ~np.isfinite(length) | (length < 1e-6)
    if not bad.any():
        return tangent
    nb = normal.reshape(-1, 3)[bad].astype(np.float64)
    axis = np.eye(3)[np.argmin(np.abs(nb), axis=1)]
    fallback = axis - np.einsum("ij,ij->i", axis, nb)[:, None] * nb
    t = t.copy()
    t[bad] = normalize(fallback)
    return t.reshape(tangent.shape).astype(np.float32)


def vertex_tangents(mesh: MeshArrays, frames: LowFrames | None = None
                    ) -> tuple[MeshArrays, np.ndarray]:
    """The mesh re-indexed so every vertex has one tangent, as vertex formats want.

    MikkTSpace gives each face *corner* a tangent; corners that share a vertex can get
    different ones (mirrored UVs, tangent splits). glTF and most engines store one
    tangent per vertex, so a vertex is split wherever its corners' (position, normal,
    UV, tangent, sign) differ, and corners with equal values share one vertex. Vertices
    come out in the order of their first corner; faces keep their order and winding.

    Returns
    -------
    mesh : `MeshArrays` with positions, normals, uvs per new vertex (float64 copies of
        the float32 frame values for normals) and faces re-indexed; parts kept.
    tangents : (V', 4) float32, xyz the unit tangent and w the bitangent sign (the glTF
        TANGENT attribute: bitangent = cross(normal, tangent.xyz) * tangent.w).
    """
    if frames is None:
        frames = low_frames(mesh)
    f = mesh.faces
    n_faces = len(f)
    pos = mesh.positions[f].reshape(-1, 3)
    uv = mesh.uvs[f].reshape(-1, 2)
    nrm = frames.normal.reshape(-1, 3).astype(np.float64)
    tan = frames.tangent.reshape(-1, 3).astype(np.float64)
    sgn = frames.sign.reshape(-1, 1).astype(np.float64)
    key = np.concatenate([pos, nrm, uv, tan, sgn], axis=1)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(first, kind="stable")  # unique rows in first-corner order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    src = first[order]  # one corner per new vertex
    out = MeshArrays(
        pos[src], rank[inverse].reshape(n_faces, 3), nrm[src], uv[src],
        mesh.face_part.copy(), list(mesh.part_names), mesh.path,
    )
    tangents = np.concatenate([tan[src], sgn[src]], axis=1).astype(np.float32)
    return out, tangents
