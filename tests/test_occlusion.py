"""Ambient occlusion, bent normals and thickness (secondary.py and the kinds ao,
bent-normal-*, thickness) against closed forms:

- a floor beside a tall wall, AO distance D: a point at distance d from the wall sees
  the wall in the cosine-weighted directions whose disk coordinate toward the wall
  exceeds k = d / D (cosine-weighted directions are uniform on the unit disk), so
  AO = 1 - (acos k - k sqrt(1 - k^2)) / pi for k < 1, else 1; its bent normal is the
  direction of the mean unoccluded direction, (-(2/3)(1 - k^2)^(3/2), 0,
  (pi/2)(k - k^3/3 + 2/3)) with x toward the wall and z up (it leans away);
- a convex shape: nothing occludes, AO = 1;
- a sphere of radius r from inside: the cosine-weighted mean chord is 4r/3.

Each texel is the mean of its samples, and the closed forms are evaluated at the
samples' own points (`rasterize.sample_offsets`), so what is left is the estimator's
error. It is stated at the default ray count and at 4x it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import bakecli
from bakecli.mesh.meshio import MeshArrays
from bakecli.rasterize import sample_offsets

D = 0.5  # the AO distance of the floor-and-wall case
X0, X1 = 0.02, 1.0  # the low-poly floor's extent from the wall (x), and y in [-0.5, 0.5]
SIZE = 64


def quad(corners) -> tuple[np.ndarray, np.ndarray]:
    p = np.array(corners, float)
    return p, np.array([[0, 1, 2], [0, 2, 3]])


def floor_and_wall() -> tuple[MeshArrays, MeshArrays]:
    """Low: the floor strip x in [X0, X1], y in [-0.5, 0.5], z = 0, uv = its x, y
    normalised. High: a wide floor (x in [0, 4], y in [-3, 3]) and a wall at x = 0 facing
    +x, 20 D tall, each with its own flat normals (smooth normals welded across the
    corner would tilt the floor's hemisphere toward the wall)."""
    lp, lf = quad([[X0, -0.5, 0], [X1, -0.5, 0], [X1, 0.5, 0], [X0, 0.5, 0]])
    uv = np.stack([(lp[:, 0] - X0) / (X1 - X0), lp[:, 1] + 0.5], 1)
    low = MeshArrays(lp, lf, np.tile([0.0, 0.0, 1.0], (4, 1)), uv)
    fp, ff = quad([[0, -3, 0], [4, -3, 0], [4, 3, 0], [0, 3, 0]])
    wp, wf = quad([[0, -3, 0], [0, 3, 0], [0, 3, 10], [0, -3, 10]])  # normal +x
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (4, 1)), np.tile([1.0, 0.0, 0.0], (4, 1))])
    high = MeshArrays(np.vstack([fp, wp]), np.vstack([ff, wf + 4]), normals)
    return low, high


def sample_points(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(SIZE, SIZE, S) x and y of each texel's sample points on the low floor."""
    off = sample_offsets(samples)
    col, row = np.meshgrid(np.arange(SIZE), np.arange(SIZE))
    u = (col[..., None] + off[:, 0]) / SIZE
    v = 1.0 - (row[..., None] + off[:, 1]) / SIZE
    return X0 + u * (X1 - X0), v - 0.5


def ao_truth(d: np.ndarray) -> np.ndarray:
    k = np.clip(d / D, 0.0, 1.0)
    return 1.0 - (np.arccos(k) - k * np.sqrt(1.0 - k * k)) / math.pi


def bent_truth(d: np.ndarray) -> np.ndarray:
    """(..., 3) unit bent normals of floor points at distance d from the wall, in the
    scene's axes (the wall lies toward -x, so the bent normal leans to +x)."""
    k = np.clip(d / D, 0.0, 1.0)
    b = np.stack([(2 / 3) * (1 - k * k) ** 1.5, np.zeros_like(k),
                  (math.pi / 2) * (k - k ** 3 / 3 + 2 / 3)], -1)
    return b / np.linalg.norm(b, axis=-1, keepdims=True)


def test_the_closed_forms_are_right() -> None:
    """The closed forms against a Monte Carlo of the same integrals (numpy, 2M points)."""
    rng = np.random.default_rng(0)
    r, phi = np.sqrt(rng.random(2_000_000)), 2 * math.pi * rng.random(2_000_000)
    x, y = r * np.cos(phi), r * np.sin(phi)
    z = np.sqrt(1 - r * r)
    for k in (0.1, 0.5, 0.9):
        open_ = x < k
        assert ao_truth(np.array(k * D)) == pytest.approx(open_.mean(), abs=2e-3)
        mean = np.array([-x[open_].sum(), y[open_].sum(), z[open_].sum()])  # x: to -x
        np.testing.assert_allclose(bent_truth(np.array(k * D)), mean / np.linalg.norm(mean),
                                   atol=2e-3)


@pytest.fixture(scope="module")
def wall_bakes() -> dict[int, bakecli.BakeResult]:
    low, high = floor_and_wall()
    out = {}
    for rays in (16, 64):  # the default, and 4x it
        out[rays] = bakecli.bake(low, high, bakecli.BakeSettings(
            size=SIZE, maps=("ao", "bent-normal-object"), ao_distance=D, ao_rays=rays))
    return out


def test_ao_beside_a_wall_is_the_closed_form(wall_bakes) -> None:
    x, _ = sample_points(4)
    truth = ao_truth(x).mean(axis=-1)
    errors = {}
    for rays, result in wall_bakes.items():
        assert result.covered.all()
        assert result.stats["secondary_rays"] == rays * result.stats["rays"]
        err = np.abs(result.maps["ao"] - truth)
        errors[rays] = (float(err.mean()), float(np.percentile(err, 99)))
    print("AO error beside the wall (mean, p99):", errors)  # noqa: T201 (shown with -s)
    # the default (16 rays x 4 samples = 64 a texel) and 4x it
    assert errors[16][0] < 0.01 and errors[16][1] < 0.04
    assert errors[64][0] < 0.6 * errors[16][0] and errors[64][1] < 0.6 * errors[16][1]
    # independent random rays: the mean |error| of a mean of 64 Bernoulli draws
    n = 4 * 16
    random_err = np.sqrt(2 / math.pi) * np.sqrt(truth * (1 - truth) / n)
    open_wall = truth < 0.999
    assert errors[16][0] < 0.5 * float(random_err[open_wall].mean())
    # far from the wall nothing occludes
    far = (x > D + 1e-6).all(axis=-1)
    assert far.any() and (wall_bakes[16].maps["ao"][far] == 1.0).all()


def rotated_about_z(mesh: MeshArrays, degrees: float) -> MeshArrays:
    a = math.radians(degrees)
    r = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    return MeshArrays(mesh.positions @ r.T, mesh.faces, mesh.normals @ r.T, mesh.uvs)


def test_ao_beside_a_wall_is_as_exact_at_any_orientation(wall_bakes) -> None:
    """The wall's edge on the floor runs along the sampling basis's axis (the floor's
    normal is z, its basis x and y) in the test above; turned about z it does not. The
    estimator's error must not depend on that (the polar map, secondary.py)."""
    x, _ = sample_points(4)
    truth = ao_truth(x).mean(axis=-1)
    low, high = floor_and_wall()
    errors = {0: float(np.abs(wall_bakes[16].maps["ao"] - truth).mean())}
    for degrees in (20, 45, 70):
        result = bakecli.bake(rotated_about_z(low, degrees), rotated_about_z(high, degrees),
                              bakecli.BakeSettings(size=SIZE, maps=("ao",), ao_distance=D))
        err = np.abs(result.maps["ao"] - truth)
        errors[degrees] = float(err.mean())
        assert err.mean() < 0.01 and np.percentile(err, 99) < 0.04, (degrees, err.mean())
    print("AO mean |error| by the wall's turn (degrees):", errors)  # noqa: T201
    assert max(errors.values()) < 1.2 * min(errors.values())


def test_bent_normals_beside_a_wall_lean_away_as_the_closed_form(wall_bakes) -> None:
    x, _ = sample_points(4)
    truth = bent_truth(x).sum(axis=2)
    truth /= np.linalg.norm(truth, axis=-1, keepdims=True)
    errors = {}
    for rays, result in wall_bakes.items():
        b = result.maps["bent-normal-object"]
        cos = np.clip(np.einsum("ijk,ijk->ij", b, truth), -1, 1)
        ang = np.degrees(np.arccos(cos))
        errors[rays] = (float(ang.mean()), float(np.percentile(ang, 99)))
    print("bent normal angle error, degrees (mean, p99):", errors)  # noqa: T201
    assert errors[16][0] < 3.0 and errors[16][1] < 8.0
    assert errors[64][0] < 0.5 * errors[16][0] and errors[64][1] < 0.5 * errors[16][1]
    near = x.mean(axis=-1) < 0.1
    assert (wall_bakes[16].maps["bent-normal-object"][near][:, 0] > 0.1).all()  # away


def uv_sphere(r: float, n_lon: int = 128, n_lat: int = 64) -> MeshArrays:
    """A lat-long sphere of radius r with outward faces and uv = (lon, lat) / (2 pi, pi);
    the seam column is duplicated so the UVs run 0..1."""
    lon = np.linspace(0, 2 * math.pi, n_lon + 1)
    lat = np.linspace(-math.pi / 2, math.pi / 2, n_lat + 1)
    LON, LAT = np.meshgrid(lon, lat)
    p = r * np.stack([np.cos(LAT) * np.cos(LON), np.cos(LAT) * np.sin(LON), np.sin(LAT)], -1)
    uv = np.stack([LON / (2 * math.pi), (LAT + math.pi / 2) / math.pi], -1)
    idx = np.arange((n_lat + 1) * (n_lon + 1)).reshape(n_lat + 1, n_lon + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    p = p.reshape(-1, 3)
    return MeshArrays(p, faces, p / r, uv.reshape(-1, 2))


def test_a_convex_shape_is_open_everywhere() -> None:
    sphere = uv_sphere(1.0, 48, 24)
    result = bakecli.bake(sphere, sphere, bakecli.BakeSettings(size=64, maps=("ao",),
                                                               ao_distance="50%"))
    ao = result.maps["ao"][result.hit]
    assert result.hit.sum() > 1000
    assert (ao == 1.0).all()


@pytest.mark.parametrize("rays", [16, 64])
def test_a_spheres_thickness_is_its_mean_chord(rays) -> None:
    r, cap = 1.0, 2.5  # the cap above the longest chord, 2r
    sphere = uv_sphere(r)
    result = bakecli.bake(sphere, sphere, bakecli.BakeSettings(
        size=64, maps=("thickness",), thickness_distance=cap, ao_rays=rays))
    thick = result.maps["thickness"][result.hit] * cap
    err = np.abs(thick - 4 * r / 3) / (4 * r / 3)
    print(f"sphere thickness at {rays} rays: mean {thick.mean():.5f} (4r/3 = "  # noqa: T201
          f"{4 * r / 3:.5f}), relative error mean {err.mean():.4f} p99 "
          f"{np.percentile(err, 99):.4f}")
    assert abs(thick.mean() - 4 * r / 3) < 0.005 * (4 * r / 3)
    assert np.percentile(err, 99) < (0.06 if rays == 16 else 0.03)


def test_the_maps_do_not_depend_on_threads_or_tiles(tmp_path, monkeypatch) -> None:
    """Each sample's directions are seeded by its texel in the whole map: the same bytes
    for 1 and 2 threads and for tiles of other sizes."""
    from bakecli import plan

    low, high = floor_and_wall()
    settings = bakecli.BakeSettings(size=32, maps=("ao", "bent-normal-tangent",
                                                   "thickness"), ao_distance=D)
    one = bakecli.bake(low, high, settings.replace(threads=1))
    two = bakecli.bake(low, high, settings.replace(threads=2))
    monkeypatch.setattr(plan, "TILE_SAMPLES", 3 * 32 * 4)
    small = bakecli.bake(low, high, settings.replace(threads=2))
    for name in settings.maps:
        assert np.array_equal(one.maps[name], two.maps[name]), name
        assert np.array_equal(one.maps[name], small.maps[name]), name


def test_batch_and_single_bakes_write_the_same_bytes(tmp_path, capsys) -> None:
    """A batch (2 worker processes, each bake on all cores) writes the secondary maps
    byte for byte as a single CLI bake on one thread."""
    from clitools import run_main

    from bakecli.mesh.meshio import write_mesh

    low, high = floor_and_wall()
    write_mesh(low, tmp_path / "wall_low.obj")
    write_mesh(high, tmp_path / "wall_high.obj")
    maps = "ao,bent-normal-object,thickness"
    (tmp_path / "bake.toml").write_text(
        f'[defaults]\nsize = 32\nmaps = {maps.split(",")!r}\nao_distance = {D}\n'
        '[[job]]\nlow = "wall_low.obj"\nhigh = "wall_high.obj"\nout = "batch"\n'
        '[[job]]\nname = "copy"\nlow = "wall_low.obj"\nhigh = "wall_high.obj"\n'
        'out = "batch2"\n'.replace("'", '"'))
    code, _, err = run_main(["-q", "batch", tmp_path / "bake.toml", "-j", 2], capsys)
    assert code == 0, err
    code, _, err = run_main(["-q", "bake", tmp_path / "wall_low.obj",
                             tmp_path / "wall_high.obj", "-o", tmp_path / "single",
                             "--size", 32, "--maps", maps, "--ao-distance", D,
                             "--threads", 1], capsys)
    assert code == 0, err
    for name in ("ao", "bent_normal_object", "thickness"):
        single = (tmp_path / "single" / f"wall_low_{name}.exr").read_bytes()
        assert (tmp_path / "batch" / f"wall_low_{name}.exr").read_bytes() == single, name
        assert (tmp_path / "batch2" / f"wall_low_{name}.exr").read_bytes() == single, name


def test_occluders_are_the_samples_group_or_all() -> None:
    """Bake groups: the floor (floor_low / floor_high) and the wall (wall_high, a group
    with no low part). With --ao-occluders group (the default) the floor's rays see only
    its own group: nothing occludes it; with all, the wall does, as the closed form."""
    low, high = floor_and_wall()
    low = MeshArrays(low.positions, low.faces, low.normals, low.uvs,
                     np.zeros(2, np.int32), ["floor_low"])
    high = MeshArrays(high.positions, high.faces, high.normals, None,
                      np.array([0, 0, 1, 1], np.int32), ["floor_high", "wall_high"])
    settings = bakecli.BakeSettings(size=SIZE, maps=("ao",), ao_distance=D)
    own = bakecli.bake(low, high, settings).maps["ao"]
    every = bakecli.bake(low, high, settings.replace(ao_occluders="all")).maps["ao"]
    assert (own == 1.0).all()
    x, _ = sample_points(4)
    assert np.abs(every - ao_truth(x).mean(axis=-1)).mean() < 0.01


def test_a_group_whose_high_parts_have_no_area_does_not_stop_the_bake() -> None:
    """A bake group whose high part has no area has an empty scene: its samples miss,
    the other group's ao is baked, and the empty scene occludes nothing."""
    low, high = floor_and_wall()
    lp = np.vstack([low.positions, low.positions + [0, 0, 5]])
    luv = np.vstack([low.uvs * [1, 0.5], low.uvs * [1, 0.5] + [0, 0.5]])
    low2 = MeshArrays(lp, np.vstack([low.faces, low.faces + 4]), None, luv,
                      np.array([0, 0, 1, 1], np.int32), ["a_low", "b_low"])
    flat = np.array([[0, 0, 5], [1, 0, 5], [2, 0, 5]], float)  # collinear: no area
    hp = np.vstack([high.positions, flat])
    high2 = MeshArrays(hp, np.vstack([high.faces, [[8, 9, 10]]]), None, None,
                       np.array([0, 0, 0, 0, 1], np.int32), ["a_high", "b_high"])
    result = bakecli.bake(low2, high2, bakecli.BakeSettings(
        size=32, maps=("ao",), ao_distance=D, max_miss=1.0))
    ao = result.maps["ao"]
    assert result.stats["rays_missed"] > 0 and result.hit[16:].any()
    assert ao[result.hit].min() < 0.9  # the wall occludes group a's floor
