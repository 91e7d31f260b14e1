"""The fast MikkTSpace (bakecli/_c/bakecli_mikkfast.c, `corner_tangents`' default) against
the reference path (mikktspace.c, ``method="reference"``), bit for bit, both bases.

Equality is of the float32 bit patterns of every tangent and sign (so -0.0 != 0.0). The
meshes: the fuzz generator of test_tangents_reference.py at thousands of triangles, lat-long
spheres with a UV seam (smooth and flat normals), the sample assets' meshes (their UVs, or a
spherical projection with its seam where they have none), random triangle soups with many
degenerate and zero-UV-area triangles, fans whose centre vertex belongs to many groups,
-0.0 beside 0.0, empty and all-degenerate inputs, and thread counts that do not divide the
work evenly. The basis "mikktspace" is also compared with the untouched reference build
(tests/mikktspace_ref) on the larger meshes.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
from mikkref import reference_tangents
from test_tangents_reference import _fuzz_mesh

from bakecli import tangents
from bakecli.mesh.meshio import load_mesh
from bakecli.tangents import corner_tangents

ROOT = Path(__file__).resolve().parent.parent
BASES = ("mikktspace", "mikktspace-blender")


def _differing(a_t, a_s, b_t, b_s) -> np.ndarray:
    """Corners whose tangent or sign bits differ."""
    return np.flatnonzero((a_t.view(np.uint32) != b_t.view(np.uint32)).any(axis=-1).ravel()
                          | (a_s.view(np.uint32) != b_s.view(np.uint32)).ravel())


def fast_status(p, n, uv, basis: str = "mikktspace") -> int:
    """What bakecli_mikk_fast itself returns: 1 done, 2 handed to the reference."""
    p, n, uv = (np.ascontiguousarray(a, np.float32) for a in (p, n, uv))
    fptr = ctypes.POINTER(ctypes.c_float)
    t = np.empty(p.shape, np.float32)
    s = np.empty(p.shape[:2], np.float32)
    return tangents._library().bakecli_mikk_fast(
        len(p), *(a.ctypes.data_as(fptr) for a in (p, n, uv, t, s)),
        int(basis == "mikktspace-blender"), 2)


def assert_fast_is_reference(p, n, uv, *, threads=None, untouched=False) -> None:
    """The fast path's tangents and signs are the reference path's, bit for bit, for both
    bases (and, with `untouched`, the untouched mikktspace.c's for "mikktspace"), and the
    fast path computed them itself (no hand-over to the reference) where the inputs are
    finite."""
    if len(p) and np.isfinite(p).all() and np.isfinite(n).all() and np.isfinite(uv).all():
        assert fast_status(p, n, uv) == 1
    for basis in BASES:
        ref = corner_tangents(p, n, uv, basis=basis, method="reference")
        got = corner_tangents(p, n, uv, basis=basis, threads=threads)
        bad = _differing(*got, *ref)
        assert bad.size == 0, (f"{basis}: {bad.size} of {ref[1].size} corners differ, first "
                               f"{bad[:6]}: {got[0].reshape(-1, 3)[bad[:3]]} vs "
                               f"{ref[0].reshape(-1, 3)[bad[:3]]}")
        if untouched and basis == "mikktspace":
            assert _differing(*got, *reference_tangents(p, n, uv)).size == 0


def _as_corners(pos, faces, normals, uvs):
    return (pos[faces].astype(np.float32), normals[faces].astype(np.float32),
            uvs[faces].astype(np.float32))


def _smooth_normals(pos: np.ndarray, faces: np.ndarray) -> np.ndarray:
    face_n = np.cross(pos[faces[:, 1]] - pos[faces[:, 0]], pos[faces[:, 2]] - pos[faces[:, 0]])
    vn = np.zeros_like(pos, dtype=np.float64)
    np.add.at(vn, faces, face_n[:, None, :])
    length = np.linalg.norm(vn, axis=1, keepdims=True)
    return np.where(length > 0, vn / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])


def _flat_normals(p: np.ndarray) -> np.ndarray:
    """(F, 3, 3) per-face normals of corner positions, as the bench's high-poly has."""
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]).astype(np.float64)
    length = np.linalg.norm(fn, axis=1, keepdims=True)
    fn = np.where(length > 0, fn / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])
    return np.repeat(fn[:, None, :], 3, axis=1).astype(np.float32)


def latlong_sphere(rows: int, cols: int):
    """A UV sphere: poles as fans, a seam column at u = 0 / 1 (duplicated vertices)."""
    theta = np.linspace(0, np.pi, rows + 1)
    phi = np.linspace(0, 2 * np.pi, cols + 1)  # the last column repeats the first: the seam
    t, f = np.meshgrid(theta, phi, indexing="ij")
    pos = np.stack([np.sin(t) * np.cos(f), np.sin(t) * np.sin(f), np.cos(t)], -1).reshape(-1, 3)
    pos[np.abs(pos) < 1e-12] = 0.0
    uv = np.stack([f / (2 * np.pi), 1 - t / np.pi], -1).reshape(-1, 2)
    idx = np.arange((rows + 1) * (cols + 1)).reshape(rows + 1, cols + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3),
                            np.stack([a, d, b], -1).reshape(-1, 3)])
    normals = pos / np.linalg.norm(pos, axis=1, keepdims=True)
    return pos, faces, normals, uv


def test_fuzz_meshes_of_thousands_of_triangles():
    """The reference tests' nasty generator (fans, non-manifold edges, duplicates, flips,
    degenerate triangles, seams, mirrored islands, zero UV area, 1e4/1e-4 scales) at 200 to
    6000 triangles, 12 meshes."""
    for seed in range(12):
        rng = np.random.default_rng(1000 + seed)
        n_tri = int(rng.integers(200, 6000))
        p, n, uv = _fuzz_mesh(rng, n_pos=max(8, n_tri // 3), n_tri=n_tri)
        try:
            assert_fast_is_reference(p, n, uv, untouched=seed < 4)
        except AssertionError as exc:
            raise AssertionError(f"seed {1000 + seed}: {exc}") from None


@pytest.mark.parametrize("flat", [False, True])
def test_latlong_sphere_with_seam(flat):
    """A 192 x 384 UV sphere (147k triangles): smooth normals (everything welds, seam and
    poles) and flat face normals (nothing welds across faces, as on the bench's high)."""
    p, n, uv = _as_corners(*latlong_sphere(192, 384))
    if flat:
        n = _flat_normals(p)
    assert_fast_is_reference(p, n, uv, untouched=not flat)


def _spherical_uvs(pos: np.ndarray) -> np.ndarray:
    """A spherical projection about the centre: a seam where atan2 wraps."""
    d = pos - pos.mean(axis=0)
    r = np.linalg.norm(d, axis=1) + 1e-30
    return np.stack([np.arctan2(d[:, 1], d[:, 0]) / (2 * np.pi) + 0.5,
                     np.arccos(np.clip(d[:, 2] / r, -1, 1)) / np.pi], 1)


SAMPLE_MESHES = sorted([*(ROOT / "sample_assets").glob("*.ply"),
                        *(ROOT / "sample_assets").glob("*.obj"),
                        *(ROOT / "tests" / "data" / "scenes").glob("*.glb")])


@pytest.mark.parametrize("path", SAMPLE_MESHES, ids=lambda p: p.name)
def test_sample_meshes(path):
    """Every sample asset and glTF test scene: their own normals, their UVs or a spherical
    projection (with a seam per corner where atan2 wraps), plus their flat normals."""
    mesh = load_mesh(path)
    pos, faces = mesh.positions.astype(np.float64), mesh.faces
    normals = mesh.normals if mesh.normals is not None else _smooth_normals(pos, faces)
    if mesh.uvs is not None:
        p, n, uv = _as_corners(pos, faces, normals, mesh.uvs)
    else:
        p, n, uv = _as_corners(pos, faces, normals, np.zeros((len(pos), 2)))
        uv = _spherical_uvs(p.reshape(-1, 3).astype(np.float64)).reshape(-1, 3, 2)
        uv = uv.astype(np.float32)
    assert_fast_is_reference(p, n, uv, untouched=True)
    assert_fast_is_reference(p, _flat_normals(p), uv)


def test_degenerate_and_zero_uv_area_soup():
    """20k triangles on a coarse grid of positions: ~25% degenerate (two corners on one
    position), ~25% with zero UV area ("group with any" triangles, whose orientation the
    first group to reach them sets), shared welded vertices everywhere."""
    rng = np.random.default_rng(7)
    pos = rng.integers(0, 12, size=(600, 3)).astype(np.float64) * 0.5
    faces = rng.integers(0, 600, size=(20000, 3))
    degenerate = rng.random(20000) < 0.25
    faces[degenerate, 2] = faces[degenerate, 0]
    uv_v = rng.random((600, 2))
    p, n, uv = _as_corners(pos, faces, _smooth_normals(pos, faces), uv_v)
    zero = rng.random(20000) < 0.25
    uv[zero] = uv[zero, :1]  # all three corners on one uv
    line = rng.random(20000) < 0.1  # collinear uvs: zero area too
    uv[line, 2] = 2 * uv[line, 1] - uv[line, 0]
    assert _differing(*corner_tangents(p, n, uv), *corner_tangents(
        p, n, uv, method="reference")).size == 0
    assert_fast_is_reference(p, n, uv, untouched=True)


def swirl_fan(ring: int, rotation: float = 0.0, scale: float = 1.0):
    """A flat fan of `ring` triangles about a centre whose UVs are the square of the
    position (a conformal map: every triangle keeps the orientation), so the tangents at
    the centre turn twice around it and opposite triangles' are exactly opposite: the
    subgroups at the 180 degree threshold split there."""
    ang = np.arange(ring) * 2 * np.pi / ring + rotation
    z = np.exp(1j * ang) * scale
    ring_pos = np.stack([z.real, z.imag, np.zeros(ring)], 1)
    pos = np.concatenate([[[0.0, 0.0, 0.0]], ring_pos])
    w = (z / scale) ** 2 / 4
    uv = np.concatenate([[[0.5, 0.5]], np.stack([w.real + 0.5, w.imag + 0.5], 1)])
    i = np.arange(ring)
    faces = np.stack([np.zeros(ring, int), 1 + i, 1 + (i + 1) % ring], 1)
    normals = np.tile([0.0, 0.0, 1.0], (len(pos), 1))
    return _as_corners(pos, faces, normals, uv)


def test_vertices_in_many_groups():
    """Fans whose centre vertex belongs to many groups or subgroups: swirl fans (subgroups
    split at opposite tangents), a 400-triangle fan with every other wedge mirrored (a new
    group per orientation change), and hard edges (per-face normals on some wedges)."""
    split = 0
    for ring in (4, 6, 8, 12, 16, 32, 64, 100):  # 64, 100: groups past the insertion sort
        for rotation in (0.0, 0.3):
            p, n, uv = swirl_fan(ring, rotation)
            assert_fast_is_reference(p, n, uv, untouched=True)
            t, _ = corner_tangents(p, n, uv)
            split += len(np.unique(t[:, 0].view(np.uint32), axis=0)) > 1
    assert split > 0  # some centre got more than one subgroup's frame

    ring = 400
    p, n, uv = swirl_fan(ring)
    uv = uv.copy()
    mirrored = (np.arange(ring) // 3) % 2 == 1
    uv[mirrored, :, 0] = 1.0 - uv[mirrored, :, 0]
    hard = np.arange(ring) % 7 == 0
    n = n.copy()
    n[hard] = np.float32([0.0, 0.6, 0.8])
    assert_fast_is_reference(p, n, uv, untouched=True)
    _, s = corner_tangents(p, n, uv)
    assert set(np.unique(s[:, 0]).tolist()) == {-1.0, 1.0}


def test_negative_zero_beside_zero():
    """Positions, normals and uvs where -0.0 and 0.0 meet: they weld (== compares them
    equal), and which corner represents them decides sign bits of zeros downstream."""
    rng = np.random.default_rng(3)
    pos, faces, normals, uv = latlong_sphere(16, 32)
    p, n, t = _as_corners(pos, faces, normals, uv)
    p = np.round(p * 2) / 2  # many exact zeros (and degenerate triangles)
    for a in (p, n, t):
        zero = (a == 0) & (rng.random(a.shape) < 0.5)
        a[zero] = -0.0
    assert np.signbit(p[p == 0]).any() and not np.signbit(p[p == 0]).all()
    assert_fast_is_reference(p, n, t, untouched=True)


def test_empty_and_all_degenerate_inputs():
    empty = np.zeros((0, 3, 3), np.float32)
    for basis in BASES:
        t, s = corner_tangents(empty, empty, np.zeros((0, 3, 2), np.float32), basis=basis)
        assert t.shape == (0, 3, 3) and s.shape == (0, 3)
    p = np.zeros((5000, 3, 3), np.float32)
    p[:, 1, 0] = np.arange(5000)  # corners 0 and 2 coincide: every triangle degenerate
    n = np.broadcast_to(np.float32([0, 0, 1]), p.shape)
    uv = np.random.default_rng(0).random((5000, 3, 2)).astype(np.float32)
    assert_fast_is_reference(p, n, uv)
    t, s = corner_tangents(p, n, uv)
    assert (t.reshape(-1, 3) == [1, 0, 0]).all() and (s == -1).all()


def test_thread_counts_that_do_not_divide_the_work():
    """50,003 triangles (a sphere plus a fuzz soup): 1, 2, 3, 5 and 7 threads, the same
    bits as the reference."""
    p1, n1, uv1 = _as_corners(*latlong_sphere(100, 200))
    p2, n2, uv2 = _fuzz_mesh(np.random.default_rng(5), n_pos=3000, n_tri=50003 - len(p1))
    p, n, uv = (np.concatenate(x) for x in ((p1, p2), (n1, n2), (uv1, uv2)))
    assert len(p) == 50003
    for basis in BASES:
        ref = corner_tangents(p, n, uv, basis=basis, method="reference")
        for threads in (1, 2, 3, 5, 7):
            got = corner_tangents(p, n, uv, basis=basis, threads=threads)
            assert _differing(*got, *ref).size == 0, (basis, threads)


def test_non_finite_inputs_take_the_reference_path():
    """A NaN or infinite input: the fast path hands the call to the reference's own code
    (whose treatment of them it does not reproduce), so the result is still its."""
    p, n, uv = _as_corners(*latlong_sphere(8, 16))
    uv[3, 1, 0] = np.nan
    p[7, 2, 1] = np.inf
    assert fast_status(p, n, uv) == 2
    assert_fast_is_reference(p, n, uv)


def test_bad_method_and_threads_are_refused():
    p, n, uv = swirl_fan(6)
    with pytest.raises(ValueError, match="method"):
        corner_tangents(p, n, uv, method="quick")
    with pytest.raises(ValueError, match="threads"):
        corner_tangents(p, n, uv, threads=0)
