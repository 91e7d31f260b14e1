"""raygen: the rays of the bake's samples, each against its closed form.

- `ray_reach`: --front / --rear in object units, as a percentage of the bounding-box
  diagonal, or the 2% default, on a box whose diagonal is known (3 x 4 x 12: 13).
- `make_rays` without a cage: the origin is P + front * n (n the renormalised
  interpolated ray normal), the direction -n, tmax = front + rear, surface_t = front;
  with a cage: from C through P, tmax = |P - C| + rear, surface_t = |P - C|; where the
  cage point is the low-poly point the ray is the cage-less one. The reference is float64
  numpy written from the module docstring.
- The compiled `sample_ray`, called one sample at a time, gives what `make_rays` gives.
"""

from __future__ import annotations

import numpy as np
import pytest

from bakecli import raygen
from bakecli.raygen import DEFAULT_FRONT_FRACTION, make_rays, ray_reach
from bakecli.settings import parse_distance

#: A box 3 x 4 x 12 (diagonal 13) away from the origin: only its extent counts.
BOX = np.array([[10, -5, 2], [13, -5, 2], [10, -1, 2], [11.5, -3, 14], [13, -1, 14]], float)


@pytest.mark.parametrize("front, rear, expect", [
    (None, None, (0.26, 0.26)),  # 2% of 13 each
    ("10%", "50%", (1.3, 6.5)),
    (0.5, 2, (0.5, 2.0)),
    ("0%", 0.0, (0.0, 0.0)),
    ("100%", None, (13.0, 0.26)),
    ("0.5", "250%", (0.5, 32.5)),  # a number as text is object units
])
def test_ray_reach_in_object_units(front, rear, expect):
    f, r, diag = ray_reach(BOX, parse_distance(front, "--front"), parse_distance(rear, "--rear"))
    assert diag == pytest.approx(13.0, rel=1e-12)
    assert (f, r) == pytest.approx(expect, rel=1e-12, abs=1e-15)


def test_ray_reach_default_is_the_fraction_of_the_diagonal_of_any_mesh():
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(50, 3)) * [1.0, 7.0, 0.1] + 100.0
    diag = np.linalg.norm(pos.max(axis=0) - pos.min(axis=0))
    f, r, d = ray_reach(pos, None, None)
    assert d == pytest.approx(diag, rel=1e-12)
    assert f == r == pytest.approx(DEFAULT_FRONT_FRACTION * diag, rel=1e-12)


def _corners(seed: int, faces: int = 3):
    """Per-corner arrays (F, 3, 3) float32: positions, ray normals of different lengths
    (not unit: make_rays renormalises the interpolated one), and random samples."""
    rng = np.random.default_rng(seed)
    position = rng.uniform(-2, 2, (faces, 3, 3)).astype(np.float32)
    normal = rng.normal(size=(faces, 3, 3))
    normal = normal / np.linalg.norm(normal, axis=2, keepdims=True)
    normal[..., 2] = np.abs(normal[..., 2]) + 0.5  # corner normals of one face roughly agree
    normal *= rng.uniform(0.3, 3.0, (faces, 3, 1))
    n = 40
    face = rng.integers(0, faces, n).astype(np.int32)
    b = rng.dirichlet([1, 1, 1], n)[:, 1:].astype(np.float32)
    return position, normal.astype(np.float32), face, b


def _lerp(corners, face, bary):
    b = bary.astype(np.float64)
    w = np.stack([1 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], axis=1)
    return np.einsum("nk,nkc->nc", w, corners[face].astype(np.float64))


@pytest.mark.parametrize("seed", range(3))
def test_rays_without_a_cage_start_front_out_along_the_ray_normal(seed):
    position, normal, face, bary = _corners(seed)
    front, rear = 0.25, 0.6
    center = np.array([1.0, -2.0, 0.5])
    origins, dirs, tmax, surface_t = make_rays(face, bary, position, normal, None, front, rear,
                                               center)
    assert origins.dtype == dirs.dtype == tmax.dtype == surface_t.dtype == np.float32
    p = _lerp(position, face, bary)
    n = _lerp(normal, face, bary)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.allclose(origins, p + front * n - center, atol=1e-5)
    assert np.allclose(dirs, -n, atol=1e-6)
    assert np.allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-6)
    assert np.allclose(tmax, front + rear, rtol=1e-7)
    assert np.allclose(surface_t, front, rtol=1e-7)
    # surface_t along the ray is the low-poly point: height = surface_t - t_hit
    back_at = origins + surface_t[:, None] * dirs + center
    assert np.allclose(back_at, p, atol=1e-5)


@pytest.mark.parametrize("seed", range(3))
def test_rays_with_a_cage_run_from_the_cage_point_through_the_low_poly(seed):
    position, normal, face, bary = _corners(seed)
    rng = np.random.default_rng(100 + seed)
    cage = (position + rng.uniform(0.05, 0.5, position.shape)).astype(np.float32)
    front, rear = 0.25, 0.6
    center = np.array([0.0, 3.0, -1.0])
    origins, dirs, tmax, surface_t = make_rays(face, bary, position, normal, cage, front, rear,
                                               center)
    p = _lerp(position, face, bary)
    c = _lerp(cage, face, bary)
    dist = np.linalg.norm(p - c, axis=1)
    assert np.allclose(origins, c - center, atol=1e-5)
    assert np.allclose(dirs, (p - c) / dist[:, None], atol=1e-5)
    assert np.allclose(tmax, dist + rear, atol=1e-6)
    assert np.allclose(surface_t, dist, atol=1e-6)
    assert not np.allclose(surface_t, front)  # the cage, not --front, sets the start


def test_a_cage_point_on_the_low_poly_falls_back_to_the_ray_normal():
    """Face 0's cage is the low-poly itself (|P - C| = 0: no direction): its rays are the
    cage-less ones; face 1's cage is pushed out and its rays come from the cage."""
    position, normal, face, bary = _corners(7, faces=2)
    cage = position.copy()
    cage[1] += np.float32(0.3)
    front, rear = 0.1, 0.2
    center = np.zeros(3)
    with_cage = make_rays(face, bary, position, normal, cage, front, rear, center)
    without = make_rays(face, bary, position, normal, None, front, rear, center)
    on = face == 0
    assert on.any() and (~on).any()
    for a, b in zip(with_cage, without, strict=True):
        assert np.array_equal(a[on], b[on])
    assert np.allclose(with_cage[3][~on], 0.3 * np.sqrt(3), atol=1e-5)  # |P - C|
    assert not np.allclose(with_cage[0][~on], without[0][~on])


@pytest.mark.parametrize("use_cage", [False, True])
def test_compiled_sample_ray_is_make_rays_one_sample_at_a_time(use_cage):
    position, normal, face, bary = _corners(11)
    cage = (position + 0.2).astype(np.float32) if use_cage else None
    front, rear = 0.3, 0.45
    center = np.array([0.5, 0.25, -0.125])
    origins, dirs, tmax, surface_t = make_rays(face, bary, position, normal, cage, front, rear,
                                               center)
    for i in range(len(face)):
        ray = raygen.sample_ray(int(face[i]), float(bary[i, 0]), float(bary[i, 1]), position,
                                normal, cage if use_cage else position, use_cage, front, rear,
                                center)
        assert len(ray) == 8
        got = np.array(ray, np.float32)
        want = np.concatenate([origins[i], dirs[i], [tmax[i], surface_t[i]]])
        assert np.allclose(got, want, rtol=1e-6, atol=1e-6), i  # float32 rounding
