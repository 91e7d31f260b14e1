"""Tests for bakecli.tangents: corner-by-corner agreement with the MikkTSpace reference."""

from __future__ import annotations

import doctest
import time
from pathlib import Path

import numpy as np
import pytest
import tangents_numba

from bakecli import tangents
from bakecli.tangents import corner_tangents, mesh_tangents

#: Reference vectors computed by mikktspace.c (see data/mikktspace/README.md).
REFERENCE_DIR = Path(__file__).resolve().parent / "data" / "mikktspace"
MESHES = ["torus_seam", "mirrored_cube", "degenerate_strip", "sphere_xatlas", "spot"]

MAX_ANGLE_DEG = 0.01


def load_reference(name: str) -> dict[str, np.ndarray]:
    """Reference corner arrays of one mesh, reshaped to (F, 3, ...); fails if missing."""
    path = REFERENCE_DIR / f"{name}.npz"
    if not path.is_file():
        pytest.fail(f"MikkTSpace reference data missing: {path}")
    with np.load(path) as data:
        return {
            "positions": data["corner_positions"].reshape(-1, 3, 3),
            "normals": data["corner_normals"].reshape(-1, 3, 3),
            "uvs": data["corner_uvs"].reshape(-1, 3, 2),
            "tangents": data["tangents"].reshape(-1, 3, 3),
            "signs": data["bitangent_sign"].reshape(-1, 3),
        }


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between row vectors, in degrees.

    Uses atan2(|a x b|, a.b) in float64: arccos of a float32 dot product near 1 would
    report ~0.02 degrees for vectors that are bit-identical but not exactly unit length.
    """
    a = a.reshape(-1, 3).astype(np.float64)
    b = b.reshape(-1, 3).astype(np.float64)
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    return np.degrees(np.arctan2(cross, np.einsum("ij,ij->i", a, b)))


def run(ref: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return corner_tangents(ref["positions"], ref["normals"], ref["uvs"])


def test_reference_present() -> None:
    assert REFERENCE_DIR.is_dir(), f"missing reference folder {REFERENCE_DIR}"
    for name in MESHES:
        assert (REFERENCE_DIR / f"{name}.npz").is_file(), f"missing {name}.npz"


@pytest.mark.parametrize("name", MESHES)
def test_matches_reference_every_corner(name: str) -> None:
    ref = load_reference(name)
    t, s = run(ref)

    angles = angle_deg(t, ref["tangents"])
    worst = int(np.argmax(angles))
    assert angles.max() <= MAX_ANGLE_DEG, (
        f"{name}: corner {worst} is {angles[worst]:.4g} deg off the reference"
    )
    mismatched = np.flatnonzero(s.reshape(-1) != ref["signs"].reshape(-1))
    assert mismatched.size == 0, f"{name}: signs differ at corners {mismatched[:20]}"


@pytest.mark.parametrize("name", MESHES)
def test_output_contract(name: str) -> None:
    ref = load_reference(name)
    t, s = run(ref)
    n_faces = ref["positions"].shape[0]
    assert t.shape == (n_faces, 3, 3) and t.dtype == np.float32
    assert s.shape == (n_faces, 3) and s.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(t, axis=-1), 1.0, atol=1e-6)
    assert np.isin(s, [-1.0, 1.0]).all()


@pytest.mark.parametrize("name", MESHES)
def test_permuting_triangles_and_corners_keeps_per_corner_result(name: str) -> None:
    ref = load_reference(name)
    t, s = run(ref)
    rng = np.random.default_rng(1234)
    n_faces = ref["positions"].shape[0]
    for _ in range(3):
        # Shuffle the triangles and rotate each triangle's corners (keeping the winding).
        rows = rng.permutation(n_faces)[:, None]
        cols = (np.arange(3)[None, :] + rng.integers(0, 3, n_faces)[:, None]) % 3
        t2, s2 = corner_tangents(
            ref["positions"][rows, cols], ref["normals"][rows, cols], ref["uvs"][rows, cols]
        )
        # Rotating corners changes the float32 rounding of the UV derivatives slightly.
        assert angle_deg(t2, t[rows, cols]).max() <= 1e-3
        np.testing.assert_array_equal(s2, s[rows, cols])


def flat_quad(u_sign: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit quad in the z = 0 plane as two triangles, normal +Z, uv = (u_sign * x, y)."""
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    positions = vertices[faces]
    normals = np.broadcast_to(np.float32([0, 0, 1]), positions.shape)
    uvs = positions[..., :2] * np.float32([u_sign, 1.0])
    return positions, normals, uvs


def test_flat_quad_uv_equals_xy_gives_plus_x_and_plus_sign() -> None:
    t, s = corner_tangents(*flat_quad(1.0))
    np.testing.assert_allclose(t, np.broadcast_to([1.0, 0.0, 0.0], t.shape), atol=1e-6)
    np.testing.assert_array_equal(s, 1.0)


def test_flat_quad_mirrored_u_gives_minus_sign() -> None:
    positions, normals, uvs = flat_quad(-1.0)
    t, s = corner_tangents(positions, normals, uvs)
    # The tangent follows +u, which now runs along -X; the bitangent still follows +v (+Y).
    np.testing.assert_allclose(t, np.broadcast_to([-1.0, 0.0, 0.0], t.shape), atol=1e-6)
    np.testing.assert_array_equal(s, -1.0)
    bitangent = s[..., None] * np.cross(normals, t)
    np.testing.assert_allclose(bitangent, np.broadcast_to([0, 1, 0], t.shape), atol=1e-6)


def test_degenerate_triangle_takes_welded_neighbour_frame() -> None:
    positions, normals, uvs = flat_quad(1.0)
    # A zero-area sliver on corner 0's vertex, with the same normal and UV: welded to it.
    sliver = positions[:1, [0, 0, 1]]
    t, s = corner_tangents(
        np.concatenate([sliver, positions]),
        np.concatenate([normals[:1], normals]),
        np.concatenate([uvs[:1, [0, 0, 1]], uvs]),
    )
    np.testing.assert_allclose(t[0], np.broadcast_to([1.0, 0.0, 0.0], (3, 3)), atol=1e-6)
    np.testing.assert_array_equal(s[0], 1.0)


def test_degenerate_triangle_without_welded_partner_keeps_default_frame() -> None:
    positions, normals, uvs = flat_quad(1.0)
    # Same sliver, but with a UV no healthy corner has: nothing to copy from, so the
    # reference's initial frame stays (tangent +X, orientation flag cleared: sign -1).
    sliver_uv = np.full((1, 3, 2), 7.0, dtype=np.float32)
    t, s = corner_tangents(
        np.concatenate([positions[:1, [0, 0, 1]], positions]),
        np.concatenate([normals[:1], normals]),
        np.concatenate([sliver_uv, uvs]),
    )
    np.testing.assert_array_equal(t[0], np.broadcast_to([1.0, 0.0, 0.0], (3, 3)))
    np.testing.assert_array_equal(s[0], -1.0)
    np.testing.assert_array_equal(s[1:], 1.0)


def test_mesh_tangents_gathers_corners() -> None:
    ref = load_reference("torus_seam")
    # Index the corner arrays as a mesh with one vertex per corner.
    n_corners = ref["positions"].shape[0] * 3
    faces = np.arange(n_corners).reshape(-1, 3)
    t, s = mesh_tangents(
        ref["positions"].reshape(-1, 3),
        faces,
        ref["normals"].reshape(-1, 3),
        ref["uvs"].reshape(-1, 2),
    )
    t_ref, s_ref = run(ref)
    np.testing.assert_array_equal(t, t_ref)
    np.testing.assert_array_equal(s, s_ref)


def test_weld_matches_brute_force() -> None:
    """The numba reference's weld (tests/tangents_numba.py, the reference of the
    "mikktspace-blender" basis) welds exactly the corners that are equal."""
    rng = np.random.default_rng(7)
    # Few distinct values so that many corners coincide; -0.0 must weld with 0.0.
    values = np.float32([-0.0, 0.0, 0.5, 1.0])
    positions = values[rng.integers(0, 4, (60, 3))]
    normals = values[rng.integers(0, 2, (60, 3))]
    uvs = values[rng.integers(2, 4, (60, 2))]
    uvs[:3] = np.nan  # a NaN compares unequal to everything, itself included
    ids = tangents_numba._weld_corners(positions, normals, uvs)
    key = np.concatenate([positions, normals, uvs], axis=1)
    same = (key[:, None, :] == key[None, :, :]).all(axis=2)
    np.fill_diagonal(same, True)
    np.testing.assert_array_equal(ids[:, None] == ids[None, :], same)


def test_edge_neighbors_match_brute_force() -> None:
    """The numba reference's edge pairing finds every twin on a manifold mesh."""
    ref = load_reference("sphere_xatlas")
    ids = tangents_numba._weld_corners(
        ref["positions"].reshape(-1, 3), ref["normals"].reshape(-1, 3), ref["uvs"].reshape(-1, 2)
    ).reshape(-1, 3)
    neighbors = tangents_numba._edge_neighbors(ids)
    # Manifold mesh: the neighbour across edge (a, b) is the triangle holding edge (b, a).
    owner = {(ids[f, e], ids[f, (e + 1) % 3]): f for f in range(len(ids)) for e in range(3)}
    for f in range(len(ids)):
        for e in range(3):
            expected = owner.get((ids[f, (e + 1) % 3], ids[f, e]), -1)
            assert neighbors[f, e] == expected


def test_rejects_bad_shapes() -> None:
    positions, normals, uvs = flat_quad(1.0)
    with pytest.raises(ValueError, match="uvs"):
        corner_tangents(positions, normals, positions)
    with pytest.raises(ValueError, match="same F"):
        corner_tangents(positions, normals[:1], uvs)


def test_empty_input() -> None:
    t, s = corner_tangents(np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3, 2)))
    assert t.shape == (0, 3, 3) and s.shape == (0, 3)


def test_docstring_examples() -> None:
    result = doctest.testmod(tangents, extraglobs={"np": np})
    assert result.failed == 0


def test_spot_is_fast_after_compile() -> None:
    ref = load_reference("spot")
    run(ref)  # compile or load the numba cache
    start = time.perf_counter()
    run(ref)
    assert time.perf_counter() - start < 0.5
