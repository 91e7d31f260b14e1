"""
tangents.py
-----------

MikkTSpace tangent frames, per face corner, matching ``genTangSpaceDefault`` of the
reference implementation (mmikk/MikkTSpace, ``mikktspace.c``) corner by corner.

Contract
========
* Input and output are **per corner**: corner ``k`` of triangle ``f``. Nothing is ever
  re-indexed, merged or reordered on the way out; corners that the algorithm welds together
  internally still get their own output slot.
* Each corner gets a **unit tangent** ``T`` (float32) and a **sign** ``s`` (+1 or -1, float32)
  that says whether the UV mapping keeps or flips orientation there. Exception, as in the
  reference: a corner whose accumulated u-direction is parallel to its normal (nothing is
  left after projecting it into the normal's plane) gets ``T = (0, 0, 0)``.
* The bitangent is never stored: ``B = s * cross(N, T)``, with ``N`` the corner normal that
  was passed in.
* A baker must use the inverse transform that MikkTSpace assumes. Per texel, interpolate the
  per-corner ``N`` and ``T`` barycentrically **without renormalising** them, then form
  ``B = s * cross(N, T)``. A tangent-space normal ``t`` maps to object space as
  ``normalize(t.x * T + t.y * B + t.z * N)``. Going the other way (object -> tangent), use the
  rows ``cross(B, N)``, ``cross(N, T)`` and ``cross(T, B)`` (the adjugate of ``[T B N]``),
  each scaled by ``sign(det([T B N]))``, then normalise the result.

Method
======
The frames are mikktspace.c's own, in float32 as it computes, from one of two compiled
implementations (bakecli/_c/, built by ``pip install``; see its README), called through
ctypes on the flat corner arrays:

* ``method="fast"`` (the default): bakecli_mikkfast.c, written for bakecli, the same
  algorithm for triangle lists with the same float operations in the same order, split
  over threads where the order does not matter (welding cells, triangles, fans) and
  replayed exactly where it does (MergeVertsFast's partitions pick the weld's
  representatives; the reference's first edge quicksort decides the order of its last,
  unsorted run of edges; a zero-UV-area triangle's orientation is set by the first group
  to reach it, so fans holding one are grouped in the reference's sequential order). An
  input that is NaN or infinite is handed to the reference.
* ``method="reference"``: mikktspace.c itself (through bakecli_mikk.c).

Both give the same bits for both bases, and the result does not depend on the thread
count: tests/test_tangents_fast.py compares them bit for bit on fuzzed non-manifold
meshes of thousands of triangles, UV spheres with seams (smooth and flat normals), the
sample assets, degenerate and zero-UV-area soups, fans with many groups and split
subgroups, -0.0 beside 0.0 and 1 to 7 threads; tests/test_tangents_reference.py compares
the default with an untouched build of mikktspace.c on 300 fuzzed meshes. Basis
"mikktspace" is ``genTangSpaceDefault``, bit for bit. Basis "mikktspace-blender" is the
same with its one bakecli option: the edge list is sorted completely before twins are
paired, where the reference leaves its last run unsorted and so can leave a twin edge
unpaired (the vertices on it then get two groups); Blender's MikkTSpace pairs every twin.

Only triangles are passed, so the reference's quad handling never applies. Inputs are
assumed finite (the loaders refuse NaN and infinite coordinates).
"""

from __future__ import annotations

import ctypes

import numpy as np

from . import system
from ._c import library
from .settings import TANGENT_BASES

__all__ = ["corner_tangents", "mesh_tangents"]

# Frame of a corner that no group reached (the reference's initial vOs = +X, and its
# zeroed orientation flag reads as sign -1): every corner of a mesh with no healthy
# triangle gets it.
_DEFAULT_TANGENT = np.array([1.0, 0.0, 0.0], dtype=np.float32)
_DEFAULT_SIGN = np.float32(-1.0)
#: corner_tangents' implementations: bakecli_mikkfast.c (the default) and mikktspace.c.
METHODS = ("fast", "reference")
#: mikktspace.c numbers corners 4*f + k in C ints: the most triangles it can take.
MAX_TRIANGLES = (2**31 - 1) // 4


#: The compiled library (bakecli/_c/library.py) and its loader, as the tests name them.
_library = library.library
_open = library.open_library


def _check_corner_array(name: str, array: np.ndarray, width: int) -> np.ndarray:
    """Validate a per-corner array of shape (F, 3, width) and return it as float32."""
    array = np.asarray(array)
    if array.ndim != 3 or array.shape[1] != 3 or array.shape[2] != width:
        raise ValueError(f"{name} must have shape (F, 3, {width}), got {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float32)


def _degenerate_triangles(positions: np.ndarray) -> np.ndarray:
    """Triangles with two exactly coinciding corner positions (mikktspace.c's test).

    Parameters
    ----------
    positions : (F, 3, 3) float32

    Returns
    -------
    (F,) bool
    """
    p0, p1, p2 = positions[:, 0], positions[:, 1], positions[:, 2]
    return (p0 == p1).all(axis=1) | (p0 == p2).all(axis=1) | (p1 == p2).all(axis=1)


def corner_tangents(
    positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray, *,
    basis: str = "mikktspace", method: str = "fast", threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """MikkTSpace tangent and bitangent sign for every face corner.

    Parameters
    ----------
    positions : (F, 3, 3) float
        Object-space position of corner ``k`` of triangle ``f``.
    normals : (F, 3, 3) float
        Corner normals, unit length (as MikkTSpace expects).
    uvs : (F, 3, 2) float
        Corner texture coordinates.
    basis : "mikktspace" (default): bit for bit mikktspace.c, as Unity, Unreal, Godot and
        most tools compute it. "mikktspace-blender": the same but with every twin edge
        paired (the module docstring; bakecli/_c/README.md), as Blender's own MikkTSpace
        (``Mesh.calc_tangents``, tested with Blender 5.0.1) pairs them; the two differ
        only where mikktspace.c's edge sort leaves a twin unpaired.
    method : "fast" (default): bakecli_mikkfast.c, threaded; "reference": mikktspace.c
        itself. The same bits either way (the module docstring, "Method").
    threads : worker threads of the fast method; None = the cores this process may use.
        The result does not depend on it.

    Returns
    -------
    tangents : (F, 3, 3) float32
        Unit tangent per corner, in the corner normal's plane, pointing along +u; (0, 0, 0)
        where the u-direction is parallel to the normal, as the reference writes.
    signs : (F, 3) float32
        +1 or -1 per corner, so that ``bitangent = sign * cross(normal, tangent)``.

    Notes
    -----
    Inputs are converted to float32, which the reference computes in. Output is per
    corner, in input order; see the module docstring for the contract. As in the
    reference, a corner that no group reaches (a triangle with unusable UVs that only
    borders the other orientation, or a degenerate triangle with no healthy welded corner)
    keeps the initial frame: tangent +X, sign -1. The call runs without the GIL.

    Examples
    --------
    >>> p = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]]])
    >>> n = np.broadcast_to([0.0, 0.0, 1.0], p.shape)
    >>> t, s = corner_tangents(p, n, p[..., :2])
    >>> t[0, 0].tolist(), s[0].tolist()
    ([1.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    """
    positions = _check_corner_array("positions", positions, 3)
    normals = _check_corner_array("normals", normals, 3)
    uvs = _check_corner_array("uvs", uvs, 2)
    n_faces = positions.shape[0]
    if normals.shape[0] != n_faces or uvs.shape[0] != n_faces:
        raise ValueError(
            f"positions, normals and uvs must have the same F, got "
            f"{positions.shape[0]}, {normals.shape[0]}, {uvs.shape[0]}"
        )
    if basis not in TANGENT_BASES:
        raise ValueError(f"basis must be one of {TANGENT_BASES}, got {basis!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if n_faces > MAX_TRIANGLES:
        raise ValueError(f"MikkTSpace takes at most {MAX_TRIANGLES} triangles, got {n_faces}")
    if threads is not None and threads < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")

    pair_every_twin = int(basis == "mikktspace-blender")
    fptr = ctypes.POINTER(ctypes.c_float)
    if method == "fast" and n_faces > 0:
        # every corner is written by the C code (degenerate and unreached ones too)
        tangents = np.empty((n_faces, 3, 3), dtype=np.float32)
        signs = np.empty((n_faces, 3), dtype=np.float32)
        done = _library().bakecli_mikk_fast(
            n_faces, positions.ctypes.data_as(fptr), normals.ctypes.data_as(fptr),
            uvs.ctypes.data_as(fptr), tangents.ctypes.data_as(fptr),
            signs.ctypes.data_as(fptr), pair_every_twin,
            min(threads or system.available_cores(), 64))
        if done == 1:
            return tangents, signs
        if done == 0:
            raise MemoryError(f"MikkTSpace failed on {n_faces} triangles (out of memory)")
        # 2: an input is NaN or infinite, which only the reference's own code reproduces

    tangents = np.tile(_DEFAULT_TANGENT, (n_faces, 3, 1))
    signs = np.full((n_faces, 3), _DEFAULT_SIGN, dtype=np.float32)
    if n_faces == 0 or _degenerate_triangles(positions).all():
        # every corner keeps the initial frame, as mikktspace.c writes it; not asked of the
        # C code, whose zero-size allocations may fail (NULL) on some C libraries
        return tangents, signs

    ok = _library().bakecli_mikk_tangents(
        n_faces, positions.ctypes.data_as(fptr), normals.ctypes.data_as(fptr),
        uvs.ctypes.data_as(fptr), tangents.ctypes.data_as(fptr), signs.ctypes.data_as(fptr),
        pair_every_twin)
    if not ok:  # only when out of memory, given triangles that are not all degenerate
        raise MemoryError(f"MikkTSpace failed on {n_faces} triangles (out of memory)")
    return tangents, signs


def mesh_tangents(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, uvs: np.ndarray, *,
    basis: str = "mikktspace", method: str = "fast", threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """MikkTSpace tangents for an indexed mesh, returned per face corner.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
        Vertex indices of each triangle.
    normals : (V, 3) float
        Unit vertex normals.
    uvs : (V, 2) float
        Vertex texture coordinates.
    basis, method, threads : as in :func:`corner_tangents`.

    Returns
    -------
    tangents : (F, 3, 3) float32
    signs : (F, 3) float32
        As :func:`corner_tangents`, for corner ``k`` of face ``f``.
    """
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (F, 3), got {faces.shape}")
    return corner_tangents(
        np.asarray(vertices)[faces], np.asarray(normals)[faces], np.asarray(uvs)[faces],
        basis=basis, method=method, threads=threads)
