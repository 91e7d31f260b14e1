"""Tests for bakecli.displace and `bakecli displace`: subdivision counts and watertightness,
linear interpolation, bilinear sampling, closed seams, the heightfield rebuilt from a bake,
the distance measure, and the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from bakecli import bake
from bakecli.cli.main import cli
from bakecli.displace import (
    compare_to,
    displace_mesh,
    distance_to_mesh,
    sample_bilinear,
    subdivide,
    subdivide_to_edge,
    surface_points,
)
from bakecli.heightmap import read_height_map
from bakecli.imagefile import write_image
from bakecli.mesh.meshio import MeshArrays, combine, load_mesh, write_mesh
from bakecli.normals import weld_positions
from bakecli.settings import BakeSettings

sys.path.insert(0, str(Path(__file__).parent))
from analytic import heightfield_pair, unit_quad  # noqa: E402

BAKECLI = Path(sys.executable).parent / "bakecli"


def soup_cube() -> MeshArrays:
    """A unit cube as a triangle soup: every corner of every triangle is its own vertex
    (36), so every edge is a UV seam and a hard edge. Each cube face gets a tile of a
    3 x 2 atlas; normals are the face normals."""
    box = trimesh.creation.box()
    tri = np.asarray(box.vertices)[np.asarray(box.faces)]  # (12, 3, 3), CCW outward
    fn = np.asarray(box.face_normals)
    side = np.argmax(np.abs(fn), axis=1) * 2 + (fn.max(axis=1) > 0.5)  # 0..5
    uvs = np.zeros((12, 3, 2))
    for f in range(12):
        axes = [a for a in range(3) if a != np.argmax(np.abs(fn[f]))]
        local = tri[f][:, axes] + 0.5  # [0, 1] within the face
        tile = np.array([side[f] % 3, side[f] // 3], float)
        uvs[f] = (tile + 0.05 + 0.9 * local) / np.array([3.0, 2.0])
    return MeshArrays(tri.reshape(-1, 3), np.arange(36).reshape(12, 3),
                      np.repeat(fn, 3, axis=0), uvs.reshape(-1, 2))


def assert_watertight(mesh: MeshArrays) -> None:
    """Closed and consistently oriented after welding by position: every directed edge
    appears exactly once and its reverse exactly once; Euler characteristic 2."""
    key = weld_positions(mesh.positions)
    f = key[mesh.faces]
    directed = np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2)
    n = key.max() + 1
    code = directed[:, 0] * n + directed[:, 1]
    uniq, counts = np.unique(code, return_counts=True)
    assert (counts == 1).all(), "a directed edge is used twice (flipped or duplicated face)"
    reverse = directed[:, 1] * n + directed[:, 0]
    assert np.isin(reverse, uniq).all(), "an edge has only one face (a hole or T-junction)"
    vertices = len(np.unique(f))
    edges = len(uniq) // 2
    assert vertices - edges + len(f) == 2


# ---------------------------------------------------------------- subdivision

@pytest.mark.parametrize("level", [0, 1, 2, 3])
def test_subdivide_counts_and_watertight(level: int) -> None:
    cube = soup_cube()
    assert_watertight(cube)
    fine = subdivide(cube, level)
    assert len(fine.faces) == 12 * 4 ** level
    assert_watertight(fine)
    # every face's children stay in its part and cover its area
    area = np.linalg.norm(np.cross(*(np.diff(fine.positions[fine.faces], axis=1).transpose(
        1, 0, 2))), axis=1) / 2
    np.testing.assert_allclose(area.reshape(12, -1).sum(axis=1), 0.5, rtol=1e-12)


def test_subdivide_shares_midpoints() -> None:
    """An indexed quad of 2 triangles keeps one vertex per point: (2^L + 1)^2 vertices."""
    for level in range(6):
        fine = subdivide(unit_quad(), level)
        assert len(fine.faces) == 2 * 4 ** level
        assert len(fine.positions) == (2 ** level + 1) ** 2
        assert len(np.unique(weld_positions(fine.positions))) == len(fine.positions)


def test_subdivide_interpolates_linearly() -> None:
    """Positions, UVs and normals are the barycentric interpolation of the corners; normals
    are normalize(sum b_k n_k), not renormalised level by level."""
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    n = np.array([[0, 0, 1], [1, 0, 1], [0, -1, 2]], float)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    uv = np.array([[0.1, 0.2], [0.9, 0.3], [0.4, 0.8]])
    tri = MeshArrays(p, np.array([[0, 1, 2]]), n, uv)
    fine = subdivide(tri, 4)
    b1, b2 = fine.positions[:, 0], fine.positions[:, 1]
    bary = np.stack([1 - b1 - b2, b1, b2], axis=1)
    np.testing.assert_allclose(fine.uvs, bary @ uv, atol=1e-14)
    expect = bary @ n
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    np.testing.assert_allclose(fine.normals, expect, atol=1e-14)
    np.testing.assert_allclose(fine.positions[:, 2], 0.0)


def test_subdivide_to_edge_refines_only_long_edges() -> None:
    cube = soup_cube()
    fine = subdivide_to_edge(cube, 0.3)
    edges = np.diff(fine.positions[fine.faces[:, [0, 1, 2, 0]]], axis=1)
    assert np.linalg.norm(edges, axis=2).max() <= 0.3
    assert_watertight(fine)
    # a big triangle and a small one far from it (parts 0 and 1): only the big one is split
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 0], [3.05, 0, 0], [3, 0.05, 0]],
                 float)
    mesh = MeshArrays(p, np.array([[0, 1, 2], [3, 4, 5]]), np.tile([0, 0, 1.0], (6, 1)),
                      p[:, :2] / 4, np.array([0, 1]))
    fine = subdivide_to_edge(mesh, 0.1)
    assert (fine.face_part == 1).sum() == 1
    assert (fine.face_part == 0).sum() == 4 ** 4  # the hypotenuse 1.41 needs 4 halvings
    edges = np.diff(fine.positions[fine.faces[:, [0, 1, 2, 0]]], axis=1)
    assert np.linalg.norm(edges, axis=2).max() <= 0.1
    area = np.linalg.norm(np.cross(*np.diff(fine.positions[fine.faces], axis=1).transpose(
        1, 0, 2)), axis=1) / 2
    np.testing.assert_allclose(area.sum(), 0.5 + 0.05 ** 2 / 2, rtol=1e-12)


# ---------------------------------------------------------------- sampling

def test_sample_bilinear_texel_centres_and_linear_fields() -> None:
    rows, cols = 6, 8
    i, j = np.mgrid[0:rows, 0:cols]
    img = 3.0 * j - 2.0 * i + 1.0  # linear in texel coordinates
    # at texel centres: the texel's own value
    uv = np.stack([(j.ravel() + 0.5) / cols, 1 - (i.ravel() + 0.5) / rows], axis=1)
    np.testing.assert_allclose(sample_bilinear(img, uv), img.ravel(), atol=1e-12)
    # between centres (not crossing a border): the linear function itself
    rng = np.random.default_rng(0)
    x = rng.uniform(0, cols - 1, 200)
    y = rng.uniform(0, rows - 1, 200)
    uv = np.stack([(x + 0.5) / cols, 1 - (y + 0.5) / rows], axis=1)
    np.testing.assert_allclose(sample_bilinear(img, uv), 3 * x - 2 * y + 1, atol=1e-12)
    # channels are sampled alike
    rgb = np.stack([img, 2 * img, -img], axis=-1)
    np.testing.assert_allclose(sample_bilinear(rgb, uv), np.stack(
        [3 * x - 2 * y + 1, 2 * (3 * x - 2 * y + 1), -(3 * x - 2 * y + 1)], 1), atol=1e-12)


def test_sample_bilinear_wrap_and_clamp_at_borders() -> None:
    img = np.arange(12.0).reshape(3, 4)
    # u = 0 lies halfway between column 3 (wrapped) and column 0; v = 1 - 0.5/3 is row 0;
    # u = 1.25 wraps to 0.25 (halfway between columns 0 and 1); v = 1 between rows 2 and 0
    uv = np.array([[0.0, 1 - 0.5 / 3], [1.25, 1 - 0.5 / 3], [0.125, 1.0]])
    np.testing.assert_allclose(sample_bilinear(img, uv), [(3 + 0) / 2, 0.5, (0 + 8) / 2])
    np.testing.assert_allclose(sample_bilinear(img, uv, wrap=False), [0.0, 3.0, 0.0])


# ---------------------------------------------------------------- displacement

def test_displaced_seams_stay_closed() -> None:
    """With a random height map, split vertices at one point move together: the displaced
    soup cube is still watertight, and each vertex moved by its group's mean height."""
    cube = soup_cube()
    height = np.random.default_rng(5).uniform(-0.05, 0.05, (32, 48)).astype(np.float32)
    for ray_normals in ("averaged", "mesh"):
        out = displace_mesh(cube, height, level=2, ray_normals=ray_normals)
        fine = subdivide(cube, 2)
        np.testing.assert_array_equal(out.faces, fine.faces)
        key = weld_positions(fine.positions)
        assert len(np.unique(weld_positions(out.positions))) == key.max() + 1
        assert_watertight(out)
        # each group's displacement is the mean of its members' sampled heights
        h = sample_bilinear(height, fine.uvs)
        mean = np.bincount(key, h) / np.bincount(key)
        moved = np.linalg.norm(out.positions - fine.positions, axis=1)
        np.testing.assert_allclose(moved, np.abs(mean[key]), atol=1e-12)


def test_constant_height_on_a_flat_quad_moves_it_up() -> None:
    out = displace_mesh(unit_quad(), np.full((4, 4), 0.25, np.float32), level=3,
                        strength=2.0)
    np.testing.assert_allclose(out.positions[:, 2], 0.5)
    np.testing.assert_allclose(out.normals, np.tile([0, 0, 1.0], (len(out.positions), 1)))


def test_displace_heightfield_from_a_bake(tmp_path: Path) -> None:
    """The heightfield pair: bake a 256^2 EXR height map, displace the quad at level 7
    (32,768 triangles) and measure the distance to the high-poly. The issue asks a mean
    < 1% of the amplitude (0.02); measured 2.0e-5 mean (0.10%), 6.1e-5 max."""
    low, high, _, _ = heightfield_pair()
    settings = BakeSettings(size=256, samples=1, maps=("height",), format="exr")
    result = bake(low, high, settings, out_dir=tmp_path)
    height, info = read_height_map(result.files[0])
    assert info.units == "object"
    amplitude = 0.02
    out = displace_mesh(low, height, level=7)
    assert len(out.faces) == 2 * 4 ** 7
    d = compare_to(out, high)
    assert d["points"] == 20_000
    assert d["mean"] < 0.01 * amplitude
    assert d["mean"] < 0.002 * amplitude, d
    assert d["max"] < 0.01 * amplitude, d
    # a coarse tessellation is measurably worse, so the figure can tell them apart
    coarse = compare_to(displace_mesh(low, height, level=4), high)
    assert coarse["mean"] > 10 * d["mean"]
    # adaptive subdivision to an edge as short as level 7's reaches the same accuracy
    adaptive = displace_mesh(low, height, max_edge=1.5 / 128)
    assert compare_to(adaptive, high)["mean"] < 0.002 * amplitude


def test_distance_to_mesh_matches_brute_force() -> None:
    _, grid, _, _ = heightfield_pair(n=41)
    # plus one huge triangle below (a ground plane): many points are nearest to it
    ground = MeshArrays(np.array([[-50, -50, -0.1], [50, -50, -0.1], [0, 50, -0.1]], float),
                        np.array([[0, 1, 2]]))
    high = combine([grid, ground])
    rng = np.random.default_rng(2)
    pts = rng.uniform([-0.2, -0.2, -0.3], [1.2, 1.2, 0.3], (300, 3))
    tri = high.positions[high.faces]
    from trimesh.triangles import closest_point

    brute = np.array([np.linalg.norm(closest_point(tri, np.repeat(p[None], len(tri), 0)) - p,
                                     axis=1).min() for p in pts])
    assert (np.abs(pts[:, 2] + 0.1) < brute - 1e-9).sum() == 0  # the plane bounds them all
    assert np.isclose(brute, np.abs(pts[:, 2] + 0.1)).sum() > 30  # and is nearest for some
    np.testing.assert_allclose(distance_to_mesh(pts, high, chunk=64), brute, atol=1e-12)
    # the sample is reproducible and spread by area
    a, b = surface_points(high, 500, seed=3), surface_points(high, 500, seed=3)
    np.testing.assert_array_equal(a, b)


def test_library_errors() -> None:
    from bakecli.errors import InputError

    quad = unit_quad()
    with pytest.raises(InputError):
        displace_mesh(quad, np.zeros((2, 2)))
    with pytest.raises(InputError):
        displace_mesh(quad, np.zeros((2, 2)), level=1, max_edge=0.1)
    with pytest.raises(InputError, match="no UVs"):
        displace_mesh(MeshArrays(quad.positions, quad.faces), np.zeros((2, 2)), level=1)
    with pytest.raises(InputError, match="triangles"):
        subdivide(quad, 12)


# ---------------------------------------------------------------- CLI

def _heightfield_files(tmp_path: Path) -> tuple[Path, Path, Path]:
    """low.obj, high.ply and an analytic 128^2 EXR height map of the heightfield pair."""
    low, high, height_fn, _ = heightfield_pair(n=201)
    low_path = write_mesh(low, tmp_path / "low.obj")
    high_path = write_mesh(high, tmp_path / "high.ply")
    u = (np.arange(128) + 0.5) / 128
    x, y = np.meshgrid(u, 1 - u)
    h_path = write_image(tmp_path / "h.exr", height_fn(x, y).astype(np.float32))
    return low_path, high_path, h_path


def test_cli_displace_prints_counts_and_distances(tmp_path: Path) -> None:
    low, high, h = _heightfield_files(tmp_path)
    out = tmp_path / "disp.obj"
    runner = CliRunner()
    res = runner.invoke(cli, ["displace", str(low), str(h), "-o", str(out), "--level", "6",
                              "--compare", str(high), "--points", "4000"])
    assert res.exit_code == 0, res.output
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("triangles=")][0]
    fields = dict(kv.split("=") for kv in line.split())
    assert int(fields["triangles"]) == 2 * 4 ** 6
    assert float(fields["mean"]) < 0.01 * 0.02 and float(fields["max"]) >= float(fields["mean"])
    written = load_mesh(out)
    assert len(written.faces) == 2 * 4 ** 6 and written.uvs is not None
    # the file holds what the library makes
    lib = displace_mesh(load_mesh(low), read_height_map(h)[0], level=6)
    np.testing.assert_allclose(np.sort(written.positions, axis=0),
                               np.sort(lib.positions, axis=0), atol=1e-7)
    res = runner.invoke(cli, ["displace", str(low), str(h), "-o", str(out), "--max-edge",
                              "0.05", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["triangles"] == len(load_mesh(out).faces) and doc["max_edge"] == 0.05
    assert "mean" not in doc


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BAKECLI), *args], capture_output=True, text=True, timeout=60)


def test_cli_missing_files_exit_2_one_line(tmp_path: Path) -> None:
    low, high, h = _heightfield_files(tmp_path)
    out = tmp_path / "disp.obj"
    for args, missing in (([tmp_path / "no.obj", h], tmp_path / "no.obj"),
                          ([low, tmp_path / "no.exr"], tmp_path / "no.exr"),
                          ([low, h, "--compare", tmp_path / "no.ply"], tmp_path / "no.ply")):
        res = _run("displace", *map(str, args), "-o", str(out))
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and str(missing) in lines[0], res.stderr
        assert not out.exists()
    res = _run("displace", str(low), str(h), "-o", str(out), "--level", "2", "--max-edge", "1")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_cli_displace_follows_the_maps_ray_normals(tmp_path: Path) -> None:
    """Without --ray-normals, displace moves along the directions the height map was baked
    with (its metadata): a map baked with averaged rays displaces like --ray-normals
    averaged, not like the default mesh; --ray-normals still overrides it."""
    from analytic import rounded_box_pair

    low, high, _, _ = rounded_box_pair()
    low_path, high_path = tmp_path / "box_low.obj", tmp_path / "box_high.ply"
    write_mesh(low, low_path)
    write_mesh(high, high_path)
    baked = _run("-q", "bake", str(low_path), str(high_path), "-o", str(tmp_path),
                 "--size", "64", "--samples", "1", "--maps", "height", "--ray-normals",
                 "averaged")
    assert baked.returncode == 0, baked.stderr
    h = tmp_path / "box_low_height.exr"
    outputs = {}
    for name, extra in {"stored": [], "averaged": ["--ray-normals", "averaged"],
                        "mesh": ["--ray-normals", "mesh"]}.items():
        out = tmp_path / f"disp_{name}.obj"
        res = _run("-q", "displace", str(low_path), str(h), "-o", str(out), "--level", "2",
                   *extra)
        assert res.returncode == 0, res.stderr
        outputs[name] = load_mesh(out).positions
    assert BakeSettings().ray_normals == "mesh"
    np.testing.assert_array_equal(outputs["stored"], outputs["averaged"])
    assert np.abs(outputs["stored"] - outputs["mesh"]).max() > 1e-3
