"""The curvature map (bakecli/maps/kinds/curvature.py, the estimate in
bakecli/curvature.py) against closed forms.

- A sphere of radius r: H = 1/r everywhere (icospheres and a latitude-longitude sphere).
- A torus of tube radius r around a circle of radius R, at tube angle phi (0 outside):
  H = (R + 2 r cos phi) / (2 r (R + r cos phi)); with R > 2 r positive everywhere, with
  R < 2 r negative around the hole. phi is read off each texel's decoded position map
  (object units), so the truth needs nothing from the curvature bake.

Low-polys carry their own parametric UVs (a coarse copy of the surface); the high-polys
are finer copies whose seam vertices are duplicated (the estimate must weld them). Maps
at 1024 x 1024, 4 samples, EXR: the decoded curvature within 1% of the truth over every
texel a ray hit (relative to H; for the torus whose H crosses zero, to its largest |H|).
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bakecli import BakeSettings, bake
from bakecli.curvature import curvature_range, mean_curvature, nice_ceil, weld
from bakecli.mapfile import read_map
from bakecli.mesh.meshio import MeshArrays

SIZE = 1024


def param_mesh(point, nu: int, nv: int, v_range=(0.0, 1.0), margin: float = 0.01
               ) -> MeshArrays:
    """The surface point(s, t) for s, t in [0, 1] x v_range as an nu x nv quad grid, split
    into triangles counter-clockwise seen from outside; UVs = (s, t) scaled into
    [margin, 1 - margin]; seam vertices duplicated (the grid is not welded)."""
    s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(*v_range, nv + 1),
                       indexing="ij")
    # the seam's copies at s = 1 are computed at s = 0: exact duplicates, as a file's
    # vertices split at a UV seam are
    p = point(np.where(s == 1.0, 0.0, s).ravel(), t.ravel())
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    t01 = (t.ravel() - v_range[0]) / (v_range[1] - v_range[0])
    uv = margin + (1 - 2 * margin) * np.stack([s.ravel(), t01], 1)
    return MeshArrays(p, faces, uvs=uv)


def torus(R: float, r: float):
    def point(s, t):
        u, v = 2 * np.pi * s, 2 * np.pi * np.where(t == 1.0, 0.0, t)
        return np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u),
                         r * np.sin(v)], 1)
    return point


def torus_h(R: float, r: float, p: np.ndarray) -> np.ndarray:
    """The closed-form mean curvature at the torus point nearest p (..., 3)."""
    rho = np.hypot(p[..., 0], p[..., 1]) - R
    phi = np.arctan2(p[..., 2], rho)
    return (R + 2 * r * np.cos(phi)) / (2 * r * (R + r * np.cos(phi)))


def sphere_band(radius: float):
    """A latitude-longitude sphere (s: longitude, t: latitude from pole to pole)."""
    def point(s, t):
        lon, lat = 2 * np.pi * s, np.pi * (t - 0.5)
        return radius * np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon),
                                  np.sin(lat)], 1)
    return point


def bake_curvature(low: MeshArrays, high: MeshArrays, **kw):
    result = bake(low, high, BakeSettings(size=SIZE, samples=4, maps=("curvature",
                                                                     "position"), **kw))
    return result


def decoded(result, name: str) -> np.ndarray:
    """The map's stored values decoded by the terms its bake recorded."""
    rec = result.recorded[name]
    return result.maps[name] * np.float64(rec["value_scale"][0]) + rec["value_offset"][0] \
        if result.maps[name].ndim == 2 else (
            result.maps[name] * np.asarray(rec["value_scale"]) + rec["value_offset"])


HIGH_SPHERES = {
    "icosphere-4": lambda: trimesh.creation.icosphere(4, radius=2.0),
    "icosphere-6": lambda: trimesh.creation.icosphere(6, radius=2.0),
    "uv-sphere-128": lambda: trimesh.creation.uv_sphere(2.0, count=[128, 128]),
}


@pytest.mark.parametrize("tessellation", sorted(HIGH_SPHERES))
def test_curvature_of_a_sphere_is_one_over_its_radius(tessellation):
    s = HIGH_SPHERES[tessellation]()
    high = MeshArrays(np.asarray(s.vertices), np.asarray(s.faces))
    low = param_mesh(sphere_band(2.0), 32, 14, v_range=(0.07, 0.93))
    result = bake_curvature(low, high)
    h = decoded(result, "curvature")[result.hit]
    assert result.hit.sum() > 0.5 * SIZE * SIZE
    err = np.abs(h * 2.0 - 1.0)
    assert err.max() < 0.01


@pytest.mark.parametrize("nu,nv", [(128, 64), (256, 128), (512, 256)])
def test_curvature_of_a_torus_along_its_tube(nu, nv):
    R, r = 1.0, 0.4
    high = param_mesh(torus(R, r), nu, nv)
    low = param_mesh(torus(R, r), 24, 12)
    result = bake_curvature(low, high)
    hit = result.hit
    h = decoded(result, "curvature")[hit]
    truth = torus_h(R, r, decoded(result, "position")[hit])
    rel = np.abs(h / truth - 1)
    assert hit.sum() > 0.9 * SIZE * SIZE
    assert rel.max() < 0.01


def test_curvature_of_a_fat_torus_is_negative_round_its_hole():
    R, r = 1.0, 0.6  # R < 2 r: H < 0 on the inner side of the tube
    high = param_mesh(torus(R, r), 256, 128)
    low = param_mesh(torus(R, r), 24, 12)
    result = bake_curvature(low, high)
    hit = result.hit
    h = decoded(result, "curvature")[hit]
    truth = torus_h(R, r, decoded(result, "position")[hit])
    assert truth.min() < -0.3 and h.min() < -0.3
    err = np.abs(h - truth) / np.abs(truth).max()
    assert err.max() < 0.01
    # stored 0.5 = flat, convex brighter: the outer rim is above, the hole's side below
    stored = result.maps["curvature"][hit]
    assert np.all((stored > 0.5) == (truth > 0)) or np.mean(
        (stored > 0.5) == (truth > 0)) > 0.999


def test_the_range_is_the_whole_assets_and_recorded(tmp_path):
    R, r = 1.0, 0.4
    high = param_mesh(torus(R, r), 128, 64)
    low = param_mesh(torus(R, r), 24, 12)
    result = bake(low, high, BakeSettings(size=64, samples=1, maps=("curvature",),
                                          format="png"), out_dir=tmp_path, keep_maps=False)
    m = read_map(result.files[0])
    rng = float(m.meta["bakecli:curvature_range"])
    assert rng == 2.0  # 99% of the area's |H| (0.42 .. 1.61) lies below 2
    (term,) = m.decode_terms()
    assert term.scale * 65535 == pytest.approx(2 * rng) and term.offset == -rng
    # a range given: the same curvature, other codes
    given = bake(low, high, BakeSettings(size=64, samples=1, maps=("curvature",),
                                         curvature_range=5.0))
    assert given.recorded["curvature"]["curvature_range"] == 5.0
    a = decoded(result, "curvature") if result.maps else None
    assert a is None  # streamed: the file holds it
    b = decoded(given, "curvature")
    hit = given.hit
    assert np.abs(m.values[hit] - b[hit]).max() < 2 * rng / 65535 + 1e-6


def test_flat_and_boundary_vertices():
    # an open flat grid: H = 0 everywhere, its boundary included
    p, f = np.meshgrid(np.linspace(0, 1, 11), np.linspace(0, 1, 11))
    pos = np.stack([p.ravel(), f.ravel(), np.zeros(121)], 1)
    idx = np.arange(121).reshape(11, 11)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), \
        idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    est = mean_curvature(pos, faces)
    assert np.abs(est.vertex).max() < 1e-12
    assert est.area.sum() == pytest.approx(1.0)
    assert curvature_range(est, np.sqrt(2)) == nice_ceil(1 / np.sqrt(2)) == 0.8
    # an open hemisphere: boundary vertices take their interior neighbours' values
    s = trimesh.creation.icosphere(4)
    keep = np.asarray(s.vertices)[np.asarray(s.faces)].mean(axis=1)[:, 2] > 0.1
    h = mean_curvature(np.asarray(s.vertices), np.asarray(s.faces)[keep]).vertex
    used = np.unique(np.asarray(s.faces)[keep])
    assert np.abs(h[used] - 1.0).max() < 0.01


def test_weld_joins_exact_duplicates_only():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [-0.0, 0, 0], [1, 1e-300, 0]], float)
    faces, inverse = weld(pos, np.array([[0, 1, 4], [2, 3, 1]]))
    assert inverse[0] == inverse[2] == inverse[3] != inverse[1] != inverse[4]
    assert faces.tolist() == [[inverse[0], inverse[1], inverse[4]],
                              [inverse[0], inverse[0], inverse[1]]]


def test_nice_ceil():
    assert [nice_ceil(x) for x in (0.5, 0.50001, 1.0, 1.7, 2.1, 7.0, 0.013, 9.0, 2.42)] == [
        0.5, 0.6, 1.0, 2.0, 2.5, 8.0, 0.015, 10.0, 2.5]


def noisy_sphere(radius: float, noise: float, subdivisions: int = 6, seed: int = 0
                 ) -> MeshArrays:
    """An icosphere of `radius` whose vertices move radially by uniform noise of
    amplitude `noise` (object units): a scan's vertex-scale noise."""
    s = trimesh.creation.icosphere(subdivisions, radius=1.0)
    d = np.asarray(s.vertices)
    r = radius + np.random.default_rng(seed).uniform(-noise, noise, len(d))
    return MeshArrays(d * r[:, None], np.asarray(s.faces))


def ball_mean_reference(points, h, area, radius):
    """The slow, obvious --curvature-radius: every vertex against every vertex."""
    out = np.empty_like(h)
    for i in range(len(points)):
        near = np.einsum("ij,ij->i", points - points[i], points - points[i]) <= radius ** 2
        out[i] = np.dot(area[near], h[near]) / area[near].sum()
    return out


def test_the_ball_average_is_the_all_pairs_reference():
    """`curvature.smoothed` (grid cells of the radius, a compiled pass) equals the
    all-pairs average on a noisy sphere, for radii below, at and above the edge length."""
    from bakecli.curvature import smoothed

    mesh = noisy_sphere(2.0, 0.01, subdivisions=3)
    est = mean_curvature(mesh.positions, mesh.faces)
    for radius in (0.05, 0.2, 0.6, 3.0):
        got = smoothed(est, radius)
        want = ball_mean_reference(est.points, est.welded, est.area, radius)
        np.testing.assert_allclose(got.welded, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(got.vertex, got.welded[est.inverse])


def test_curvature_radius_averages_a_scans_noise_out():
    """A sphere r = 2 whose vertices carry radial noise of 0.0005 (1.3% of its 0.038
    edges): per vertex the estimate is mostly noise (p99 error over 100%, and the
    default range is the noise's); averaged over a ball of 0.3 it is 1/r within 5% at
    p99 (1.5% mean) and the default range is the sphere's. Recorded in the map."""
    high = noisy_sphere(2.0, 0.0005)
    low = param_mesh(sphere_band(2.0), 32, 14, v_range=(0.07, 0.93))
    raw = bake_curvature(low, high)
    smooth = bake_curvature(low, high, curvature_radius=0.3)
    err_raw = np.abs(decoded(raw, "curvature")[raw.hit] * 2.0 - 1.0)
    err = np.abs(decoded(smooth, "curvature")[smooth.hit] * 2.0 - 1.0)
    assert np.percentile(err_raw, 99) > 1.0
    assert raw.recorded["curvature"]["curvature_range"] > 1.0
    assert np.percentile(err, 99) < 0.05 and err.mean() < 0.015, (
        np.percentile(err, 99), err.mean())
    rec = smooth.recorded["curvature"]
    assert rec["curvature_radius"] == 0.3 and "ball of radius 0.3" in rec[
        "curvature_estimate"]
    assert rec["curvature_range"] == 0.6  # 1/r = 0.5, rounded up
    as_percent = bake_curvature(low, high, curvature_radius="1%")
    diagonal = float(np.linalg.norm(np.ptp(high.positions, axis=0)))
    assert as_percent.recorded["curvature"]["curvature_radius"] == pytest.approx(
        0.01 * diagonal)


def test_a_smooth_surface_keeps_its_curvature_under_a_small_radius():
    """Averaging is no bias where the curvature is smooth: the torus R = 1, r = 0.4
    averaged over 0.02 stays within 1% of its closed form."""
    R, r = 1.0, 0.4
    high = param_mesh(torus(R, r), 256, 128)
    low = param_mesh(torus(R, r), 24, 12)
    result = bake_curvature(low, high, curvature_radius=0.02)
    hit = result.hit
    truth = torus_h(R, r, decoded(result, "position")[hit])
    assert np.abs(decoded(result, "curvature")[hit] / truth - 1).max() < 0.01


def test_a_radius_taking_in_the_whole_mesh_is_refused(tmp_path):
    from bakecli.curvature import MAX_RADIUS_PAIRS, smoothed
    from bakecli.errors import InputError

    est = mean_curvature(*(lambda m: (m.positions, m.faces))(noisy_sphere(2.0, 0.0, 4)))
    pairs = len(est.welded) ** 2
    assert pairs < MAX_RADIUS_PAIRS  # this one is allowed, and is the plain mean
    whole = smoothed(est, 100.0)
    np.testing.assert_allclose(whole.welded, np.dot(est.area, est.welded) / est.area.sum())
    import bakecli.curvature as curvature

    old = curvature.MAX_RADIUS_PAIRS
    curvature.MAX_RADIUS_PAIRS = pairs // 2
    try:
        with pytest.raises(InputError, match="too much of the high-poly"):
            smoothed(est, 100.0)
    finally:
        curvature.MAX_RADIUS_PAIRS = old
    with pytest.raises(InputError, match="too small"):
        smoothed(est, 1e-300)


@pytest.mark.parametrize("radius", [0, "0%", -1, "x"])
def test_a_radius_of_nothing_is_refused(radius):
    from bakecli.errors import InputError

    with pytest.raises(InputError, match="--curvature-radius"):
        BakeSettings(curvature_radius=radius)
