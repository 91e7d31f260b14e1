"""Rays that neither miss nor skew (issue 4), each case against closed-form truth.

- A hard-edged cube (24 vertices, split normals) against a rounded box: with averaged
  ray normals every UV-covered texel is hit and the normals match the analytic rounded
  box at the analytic ray hit; with the mesh's split normals (the default) exactly the
  texels whose rays pass beside the high-poly miss; hybrid rays (averaged where the UVs
  run on across a hard edge) miss exactly where their analytic rays do.
- An explicit cage equal to the low-poly pushed out by --front along the averaged normals
  bakes the same maps as averaged rays without a cage (the automatic cage).
- Bake groups: two interpenetrating parts, in one GLB or in one file per part, each see
  only their own high-poly.
- A floating detail, --hit nearest, --ignore-backfaces, --debug-rays, the miss policy
  (--max-miss, the CLI's exit 1) and percentage distances.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from analytic import (
    angle_deg,
    box_net_uvs,
    grid_mesh,
    heightfield_pair,
    rounded_box_pair,
    unit_quad,
)

from bakecli import BakeSettings, bake
from bakecli.errors import BakeFailed
from bakecli.imagefile import read_image
from bakecli.mesh.meshio import MeshArrays, combine, load_mesh, write_mesh
from bakecli.normals import averaged_normals, normalize, uv_welded_normals
from bakecli.rasterize import TriangleIndex, rasterize_tile, sample_offsets, uv_to_texel
from bakecli.raydebug import DEBUG_RAY_COLOURS
from bakecli.shading import interpolate

BOX_SIZE = 256
#: the box tests measure the averaged ray normals against the analytic truth; the default
#: (mesh) and hybrid have their own tests below
BOX_SETTINGS = BakeSettings(size=BOX_SIZE, samples=1, ray_normals="averaged",
                            maps=("normal-object", "normal-tangent", "height"))
QUAD_SETTINGS = BakeSettings(size=128, samples=1, maps=("normal-object", "height"))
BAKECLI = Path(sys.executable).with_name("bakecli")


def texel_rays(low: MeshArrays, size: tuple[int, int], ray_normals: np.ndarray):
    """Per covered texel centre, independently of the bake's tile loop: (rows, cols, face,
    surface point P (n, 3), unit ray normal n (n, 3)), float64."""
    index = TriangleIndex(uv_to_texel(low.uvs[low.faces], size), size)
    face, bary, _ = rasterize_tile(index, 0, size[1], sample_offsets(1))
    rows, cols = np.nonzero(face[0] >= 0)
    f = face[0][rows, cols]
    b = bary[0][rows, cols].astype(np.float64)
    pos = interpolate(low.positions[low.faces], f, b)
    n = normalize(interpolate(ray_normals[low.faces], f, b))
    return rows, cols, f, pos, n


def sphere_trace(origin: np.ndarray, direction: np.ndarray, distance, t_max: float,
                 steps: int = 400) -> np.ndarray:
    """Distance along each ray to the first zero of the signed distance `distance`
    (exact first hit from outside); inf where the ray does not reach it within t_max."""
    t = np.zeros(len(origin))
    active = np.arange(len(origin))
    for _ in range(steps):  # each step is safe: no surface is nearer than the distance
        d = distance(origin[active] + t[active, None] * direction[active])
        t[active] = np.minimum(t[active] + d, t_max + 1.0)
        active = active[(d > 1e-12) & (t[active] <= t_max)]
        if not len(active):
            break
    d = distance(origin + t[:, None] * direction)
    return np.where((np.abs(d) < 1e-9) & (t <= t_max), t, np.inf)


# --- hard edges: a 24-vertex cube against a rounded box -------------------------------------


@pytest.fixture(scope="module")
def box():
    return rounded_box_pair()


@pytest.fixture(scope="module")
def box_averaged(box):
    low, high, _, _ = box
    return bake(low, high, BOX_SETTINGS)


@pytest.fixture(scope="module")
def box_truth(box, box_averaged):
    """The analytic first hit of every texel's default ray on the rounded box."""
    low, _, distance, normal = box
    front, rear = box_averaged.stats["front"], box_averaged.stats["rear"]
    rows, cols, face, pos, n = texel_rays(low, BOX_SETTINGS.size,
                                          averaged_normals(low.positions, low.normals))
    t = sphere_trace(pos + front * n, -n, distance, front + rear)
    hit = pos + (front - t)[:, None] * n
    return {"rows": rows, "cols": cols, "face": face, "pos": pos, "n": n,
            "height": front - t, "point": hit, "normal": normal(hit)}


def test_cube_is_hard_edged_with_uv_gaps(box):
    low = box[0]
    assert len(low.positions) == 24 and len(low.faces) == 12
    # split normals: 8 corners, each with 3 different face normals
    assert len(np.unique(low.positions, axis=0)) == 8
    assert len(np.unique(np.round(low.normals, 9), axis=0)) == 6
    # per-face islands 0.3 wide with gaps between them
    uv = low.uvs[low.faces].reshape(6, 6, 2)
    assert np.allclose(np.ptp(uv, axis=1), 0.3)


def test_averaged_rays_hit_every_covered_texel(box_averaged, box_truth):
    st = box_averaged.stats
    assert st["texels_missed"] == 0 and st["rays_missed"] == 0
    assert np.array_equal(box_averaged.hit, box_averaged.covered)
    assert st["texels_covered"] == len(box_truth["rows"])
    # and the analytic rays all reach the rounded box within front + rear too
    assert np.isfinite(box_truth["height"]).all()


def test_averaged_rays_bake_the_rounded_edges(box, box_averaged, box_truth):
    """Object-space normals against the analytic normal at the analytic hit; the height
    against the analytic hit distance."""
    tr = box_truth
    rows, cols = tr["rows"], tr["cols"]
    height = box_averaged.maps["height"][rows, cols]
    h_err = np.abs(height - tr["height"])
    assert h_err.max() < 2e-4, h_err.max()  # chord sag of the tessellation is ~5e-5
    # reconstructed from the bake alone (P + height * n) the hit lies on the surface
    baked_hit = tr["pos"] + height[:, None] * tr["n"]
    assert np.abs(box[2](baked_hit)).max() < 2e-4
    err = angle_deg(box_averaged.maps["normal-object"][rows, cols], tr["normal"])
    on_bend = np.sort(np.abs(tr["point"]), axis=1)[:, 1] > 0.95 - 1e-9  # rounded part
    assert on_bend.sum() > 1500  # the case does test the edges: ~5% of the texels
    assert np.percentile(err, 99) < 0.05, np.percentile(err, 99)  # issue floor 2 deg
    assert np.percentile(err[on_bend], 99) < 0.05, np.percentile(err[on_bend], 99)


def test_tangent_space_uses_the_low_polys_own_frame(box, box_averaged, box_truth):
    """Rays follow the averaged normals, but the tangent-space map is expressed in the
    cube's split face normals and UV axes: flat parts are exactly (0, 0, 1)."""
    low = box[0]
    tr = box_truth
    tan = box_averaged.maps["normal-tangent"][tr["rows"], tr["cols"]]
    # each face's frame: T and B the directions in which u and v grow, N its face normal
    p = low.positions[low.faces[tr["face"]]]
    uv = low.uvs[low.faces[tr["face"]]]
    edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=2)  # (n, 3, 2)
    duv = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=2)  # (n, 2, 2)
    tb = edges @ np.linalg.inv(duv)  # dP = T du + B dv
    T, B = normalize(tb[..., 0]), normalize(tb[..., 1])
    N = low.normals[low.faces[tr["face"], 0]]
    expect = np.stack([np.einsum("ij,ij->i", tr["normal"], a) for a in (T, B, N)], axis=1)
    err = angle_deg(tan, expect)
    flat = np.sort(np.abs(tr["point"]), axis=1)[:, 1] < 0.95 - 1e-6
    assert angle_deg(tan[flat], np.array([0.0, 0.0, 1.0])).max() < 0.01
    assert np.percentile(err, 99) < 0.05, np.percentile(err, 99)


def test_mesh_ray_normals_miss_beside_hard_edges(box, box_averaged):
    """With the split normals, rays within `inset` of an edge run parallel past the
    high-poly: exactly those texels miss (about 5%), which the averaged default fills."""
    low, high, _, _ = box
    result = bake(low, high, BOX_SETTINGS, ray_normals="mesh", maps=("height",))
    rows, cols, _, pos, _ = texel_rays(low, BOX_SETTINGS.size, low.normals)
    # a texel's ray misses when its point is beyond the high-poly's flat side (|x| > b)
    beside = np.sort(np.abs(pos), axis=1)[:, 1] > 0.975
    missed = ~result.hit[rows, cols]
    assert np.array_equal(missed, beside)
    st = result.stats
    assert st["texels_missed"] == beside.sum()
    assert 0.04 < st["miss_fraction"] < 0.06, st["miss_fraction"]  # 1 - 0.975^2 = 4.9%
    assert box_averaged.stats["miss_fraction"] == 0.0
    # the missed texels are filled by padding from their hit neighbours, not left at 0
    filled = result.maps["height"][rows[missed], cols[missed]]
    assert (filled >= st["height_min"]).all() and (filled <= st["height_max"]).all()
    assert st["height_max"] < -0.02  # every hit is >= inset below the cube: 0 is not one


def test_default_ray_normals_are_the_mesh_normals(box):
    """No --ray-normals bakes what --ray-normals mesh bakes (issue 13: the choice measured
    closest to the high-poly and to Blender's bake)."""
    low, high, _, _ = box
    settings = BOX_SETTINGS.replace(size=64, maps=("height",))
    default = bake(low, high, BakeSettings(size=64, samples=1, maps=("height",)))
    mesh = bake(low, high, settings, ray_normals="mesh")
    assert BakeSettings().ray_normals == "mesh"
    assert np.array_equal(default.hit, mesh.hit)
    assert np.array_equal(default.maps["height"], mesh.maps["height"])


def test_hybrid_rays_are_the_mesh_rays_where_every_hard_edge_is_uv_split(box):
    """The cube's faces are separate UV islands: hybrid bakes what mesh bakes, bit for bit
    (misses beside the edges included)."""
    low, high, _, _ = box
    hybrid = bake(low, high, BOX_SETTINGS, ray_normals="hybrid", maps=("height",))
    mesh = bake(low, high, BOX_SETTINGS, ray_normals="mesh", maps=("height",))
    assert np.array_equal(hybrid.hit, mesh.hit)
    assert np.array_equal(hybrid.maps["height"], mesh.maps["height"])


def test_hybrid_rays_average_across_uv_continuous_hard_edges(box):
    """The cube unwrapped as one net (UVs continuous across 5 hard edges, split across
    7): the bake misses exactly the texels whose analytic hybrid ray (directions welded by
    position and UV) passes beside the rounded box, which are fewer than with mesh rays
    and lie only beside split edges; hit texels get the analytic height."""
    low, high, distance, _ = box
    net = MeshArrays(low.positions, low.faces, low.normals,
                     box_net_uvs(low.positions, low.normals))
    result = bake(net, high, BOX_SETTINGS, ray_normals="hybrid", maps=("height",))
    front, rear = result.stats["front"], result.stats["rear"]
    rows, cols, _, pos, n = texel_rays(net, BOX_SETTINGS.size,
                                       uv_welded_normals(net.positions, net.uvs, net.normals))
    t = sphere_trace(pos + front * n, -n, distance, front + rear)
    missed = ~result.hit[rows, cols]
    assert np.array_equal(missed, ~np.isfinite(t))
    mesh = bake(net, high, BOX_SETTINGS, ray_normals="mesh", maps=("height",))
    assert 0 < missed.sum() < (~mesh.hit[rows, cols]).sum()
    height = result.maps["height"][rows, cols]
    assert np.abs(height - (front - t))[~missed].max() < 2e-4


def test_cli_bakes_hybrid_rays_and_records_them(box, tmp_path):
    """`bakecli bake --ray-normals hybrid` writes the library's hybrid bake and says so
    in the map's metadata (what preview and displace read back); a bake without the
    option records the default, mesh."""
    import json

    low, high, _, _ = box
    net = MeshArrays(low.positions, low.faces, low.normals,
                     box_net_uvs(low.positions, low.normals))
    write_mesh(net, tmp_path / "net_low.obj")
    write_mesh(high, tmp_path / "net_high.ply")
    for mode in ("hybrid", None):
        out = tmp_path / str(mode)
        args = [str(BAKECLI), "-q", "bake", str(tmp_path / "net_low.obj"),
                str(tmp_path / "net_high.ply"), "-o", str(out), "--size", "64", "--samples",
                "1", "--maps", "height"] + (["--ray-normals", mode] if mode else [])
        assert subprocess.run(args, capture_output=True).returncode == 0
        info = subprocess.run([str(BAKECLI), "info", str(out / "net_low_height.exr"),
                               "--json"], capture_output=True, text=True)
        assert json.loads(info.stdout)["bakecli"]["settings"]["ray_normals"] == (mode or "mesh")
    lib = bake(load_mesh(tmp_path / "net_low.obj"), load_mesh(tmp_path / "net_high.ply"),
               BakeSettings(size=64, samples=1, maps=("height",), ray_normals="hybrid"))
    written = read_image(tmp_path / "hybrid" / "net_low_height.exr")[0][..., 0]
    np.testing.assert_array_equal(written, lib.maps["height"])
    default = read_image(tmp_path / "None" / "net_low_height.exr")[0][..., 0]
    assert not np.array_equal(written, default)  # net UVs: hybrid differs from mesh


def test_uv_welded_normals_match_a_per_vertex_reference():
    """Against the definition, one vertex at a time: the normalised mean of the normals
    of the vertices with exactly its position and UV (fixed seed; ties and -0.0 too)."""
    rng = np.random.default_rng(13)
    positions = rng.integers(0, 4, (300, 3)).astype(np.float64) * 0.5
    positions[rng.random(300) < 0.1, 0] = -0.0
    uvs = rng.integers(0, 3, (300, 2)).astype(np.float64) / 3
    normals = normalize(rng.normal(size=(300, 3)))
    got = uv_welded_normals(positions, uvs, normals)
    for i in range(len(positions)):
        same = (positions == positions[i]).all(axis=1) & (uvs == uvs[i]).all(axis=1)
        mean = normals[same].sum(axis=0)
        np.testing.assert_allclose(got[i], mean / np.linalg.norm(mean), atol=1e-12)
    assert np.array_equal(uv_welded_normals(positions, None, normals),
                          averaged_normals(positions, normals))


# --- cages --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cage_file(box, box_averaged, tmp_path_factory):
    """The cube pushed out by the default front distance along its averaged normals."""
    low = box[0]
    front = box_averaged.stats["front"]
    cage = MeshArrays(low.positions + front * averaged_normals(low.positions, low.normals),
                      low.faces, low.normals, low.uvs)
    path = tmp_path_factory.mktemp("cage") / "cube_cage.obj"
    write_mesh(cage, path)
    return path


def test_explicit_cage_bakes_like_the_automatic_one(box, box_averaged, cage_file):
    low, high, _, _ = box
    caged = bake(low, high, BOX_SETTINGS, cage=str(cage_file))
    assert caged.stats["texels_missed"] == 0
    assert np.array_equal(caged.hit, box_averaged.hit)
    cov = caged.covered
    # same ray lines, same far end (P - rear n): the same hits
    h_diff = np.abs(caged.maps["height"] - box_averaged.maps["height"])[cov]
    assert h_diff.max() < 1e-5, h_diff.max()
    for name in ("normal-object", "normal-tangent"):
        err = angle_deg(caged.maps[name][cov], box_averaged.maps[name][cov])
        assert err.max() < 0.01, (name, err.max())


def test_debug_ray_length_is_front_plus_rear_or_cage_distance(box, cage_file, tmp_path):
    low, high, _, _ = box
    settings = BOX_SETTINGS.replace(size=128, maps=("height",), debug_rays=True)
    plain = bake(low, high, settings, out_dir=tmp_path / "plain")
    front, rear = plain.stats["front"], plain.stats["rear"]
    length, meta, _ = read_image(tmp_path / "plain" / "mesh_raylength.exr")
    cov = plain.covered
    assert np.allclose(length[..., 0][cov], front + rear, rtol=1e-6)
    assert (length[..., 0][~cov] == 0).all()
    assert meta["bakecli:map"] == "ray-length"
    caged = bake(low, high, settings, cage=str(cage_file), out_dir=tmp_path / "cage")
    rows, cols, _, _, _ = texel_rays(low, (128, 128), low.normals)
    # the cage point is P + front * (interpolated averaged normal), not renormalised
    index = TriangleIndex(uv_to_texel(low.uvs[low.faces], (128, 128)), (128, 128))
    face, bary, _ = rasterize_tile(index, 0, 128, sample_offsets(1))
    m = interpolate(averaged_normals(low.positions, low.normals)[low.faces],
                    face[0][rows, cols], bary[0][rows, cols].astype(np.float64))
    expect = front * np.linalg.norm(m, axis=1) + rear
    got, _, _ = read_image(tmp_path / "cage" / "mesh_raylength.exr")
    assert np.allclose(got[rows, cols, 0], expect, rtol=1e-5)
    assert np.allclose(caged.debug["ray-length"][rows, cols], expect, rtol=1e-5)
    assert got[rows, cols, 0].min() < front + rear - 0.01  # the corners: |m| = 1/sqrt(3)


# --- bake groups --------------------------------------------------------------------------


def _quad_part(u0: float) -> trimesh.Trimesh:
    """The unit quad at z = 0 with its UVs in the half [u0, u0 + 0.5] x [0, 1]."""
    q = unit_quad()
    uv = np.stack([u0 + 0.5 * q.uvs[:, 0], q.uvs[:, 1]], axis=1)
    visual = trimesh.visual.TextureVisuals(uv=uv,
                                           material=trimesh.visual.material.PBRMaterial())
    return trimesh.Trimesh(q.positions, q.faces, vertex_normals=q.normals, visual=visual,
                           process=False)


def _trimesh(m: MeshArrays) -> trimesh.Trimesh:
    return trimesh.Trimesh(m.positions, m.faces, vertex_normals=m.normals, process=False)


def _write_glb(path: Path, parts: dict[str, trimesh.Trimesh]) -> Path:
    scene = trimesh.Scene()
    for name, mesh in parts.items():
        scene.add_geometry(mesh, node_name=name, geom_name=name + "_geometry")
    scene.export(str(path))
    return path


@pytest.fixture(scope="module")
def two_parts(tmp_path_factory):
    """Two low quads at the same place (UVs in the left / right half of a 256 x 128 map)
    and two interpenetrating height fields of different frequency, in GLB scenes named
    a_low/b_low and a_high/b_high, and as one PLY file per high part."""
    folder = tmp_path_factory.mktemp("groups")
    _, high_a, h_a, n_a = heightfield_pair(n=201, waves=2.0)
    _, high_b, h_b, n_b = heightfield_pair(n=201, waves=3.0)
    low = _write_glb(folder / "parts_low.glb", {"a_low": _quad_part(0.0),
                                                "b_low": _quad_part(0.5)})
    high = _write_glb(folder / "parts_high.glb", {"a_high": _trimesh(high_a),
                                                  "b_high": _trimesh(high_b)})
    files = [write_mesh(high_a, folder / "a_high.ply"), write_mesh(high_b, folder / "b_high.ply")]
    return {"low": low, "high": high, "files": files, "height": (h_a, h_b),
            "normal": (n_a, n_b)}


def _part_errors(result, height_fns, normal_fns):
    """Per part half of the map: (height error vs own, vs other, normal p99 vs own)."""
    h, w = result.covered.shape
    rows, cols = np.nonzero(result.covered)
    part = (cols >= w // 2).astype(int)
    x = (cols - part * (w // 2) + 0.5) / (w // 2)
    y = 1.0 - (rows + 0.5) / h
    out = []
    for k in (0, 1):
        sel = part == k
        hx = result.maps["height"][rows[sel], cols[sel]]
        own = np.abs(hx - height_fns[k](x[sel], y[sel])).max()
        other = np.abs(hx - height_fns[1 - k](x[sel], y[sel])).max()
        err = angle_deg(result.maps["normal-object"][rows[sel], cols[sel]],
                        normal_fns[k](x[sel], y[sel]))
        out.append((own, other, np.percentile(err, 99)))
    return out


def test_glb_node_names_are_part_names(two_parts):
    low = load_mesh(two_parts["low"])
    high = load_mesh(two_parts["high"])
    assert sorted(low.part_names) == ["a_low", "b_low"]
    assert sorted(high.part_names) == ["a_high", "b_high"]
    a = low.part_names.index("a_low")
    # the UVs survive glTF's flipped v: part a is the left half of the map
    assert low.uvs[low.faces[low.face_part == a]][..., 0].max() <= 0.5 + 1e-6


def test_each_part_sees_only_its_own_high_poly(two_parts):
    settings = QUAD_SETTINGS.replace(size=(256, 128))
    result = bake(two_parts["low"], two_parts["high"], settings)
    assert result.stats["texels_missed"] == 0
    for own, other, p99 in _part_errors(result, two_parts["height"], two_parts["normal"]):
        assert own < 2e-4, own  # amplitude 0.02: a 1% error
        assert other > 0.02, other  # the other part's surface is far from this one
        assert p99 < 1.0, p99
    # without groups each quad bakes whichever surface is outermost: both wrong
    mixed = bake(two_parts["low"], two_parts["high"], settings, groups=False)
    for own, _, _ in _part_errors(mixed, two_parts["height"], two_parts["normal"]):
        assert own > 0.01, own


def test_one_file_per_high_part_is_named_by_its_stem(two_parts):
    assert [load_mesh(p).part_names for p in two_parts["files"]] == [["a_high"], ["b_high"]]
    settings = QUAD_SETTINGS.replace(size=(256, 128))
    result = bake(two_parts["low"], [str(p) for p in two_parts["files"]], settings)
    for own, other, _ in _part_errors(result, two_parts["height"], two_parts["normal"]):
        assert own < 2e-4 and other > 0.02, (own, other)


# --- floaters, layers, back faces ---------------------------------------------------------


def _plane(z: float, lo: float = -0.1, hi: float = 1.1, n: int = 9, up: bool = True,
           slope: float = 0.0, x_hi: float | None = None) -> MeshArrays:
    """A plane z = z + slope * (x - 0.5) over [lo, x_hi] x [lo, hi], facing +z (or -z)."""
    x, y, faces = grid_mesh(n, 0.0, 1.0)
    x = lo + x * ((hi if x_hi is None else x_hi) - lo)
    y = lo + y * (hi - lo)
    normal = normalize(np.array([-slope, 0.0, 1.0]))
    if not up:
        faces, normal = faces[:, ::-1], -normal
    return MeshArrays(np.stack([x, y, z + slope * (x - 0.5)], 1), faces,
                      np.tile(normal, (len(x), 1)))


def _quad_texels(result):
    h, w = result.covered.shape
    rows, cols = np.nonzero(result.covered)
    return rows, cols, (cols + 0.5) / w, 1.0 - (rows + 0.5) / h


def test_floating_detail_shows_in_the_maps():
    """A small tilted plate hovering 0.002..0.022 above a flat high-poly, inside the
    default front distance (2% of the diagonal, 0.028), as artists use floaters."""
    plate = _plane(0.012, lo=0.3, hi=0.7, n=5, slope=0.05)
    high = combine([_plane(0.0), plate])
    result = bake(unit_quad(), high, QUAD_SETTINGS)
    assert result.stats["front"] > 0.022
    rows, cols, u, v = _quad_texels(result)
    on = (u > 0.3) & (u < 0.7) & (v > 0.3) & (v < 0.7)
    assert 0.1 < on.mean() < 0.2
    expect_h = np.where(on, 0.012 + 0.05 * (u - 0.5), 0.0)
    assert np.abs(result.maps["height"][rows, cols] - expect_h).max() < 1e-5
    expect_n = np.where(on[:, None], plate.normals[0], [0.0, 0.0, 1.0])
    assert angle_deg(result.maps["normal-object"][rows, cols], expect_n).max() < 0.01


def test_rays_exactly_through_shared_edges_do_not_leak():
    """The plane's grid diagonals run through the texel centres u = v: every such ray
    must hit the top layer, not slip between two triangles to the one below."""
    high = combine([_plane(0.01), _plane(-0.005)])
    result = bake(unit_quad(), high, QUAD_SETTINGS.replace(maps=("height",)))
    diagonal = np.eye(128, dtype=bool)[::-1]  # row i, column 127 - i: u = v
    assert np.allclose(result.maps["height"][diagonal], 0.01, atol=1e-6)
    assert np.allclose(result.maps["height"], 0.01, atol=1e-6)


@pytest.mark.parametrize("upper, lower, nearest", [
    (0.015, -0.005, -0.005),  # the lower layer is nearer the low-poly surface
    (0.004, -0.012, 0.004),   # the upper one is
])
def test_hit_nearest_picks_the_layer_nearest_the_low_poly(upper, lower, nearest):
    high = combine([_plane(upper), _plane(lower)])
    first = bake(unit_quad(), high, QUAD_SETTINGS)
    near = bake(unit_quad(), high, QUAD_SETTINGS, hit="nearest")
    rows, cols, _, _ = _quad_texels(first)
    assert np.allclose(first.maps["height"][rows, cols], upper, atol=1e-6)
    assert np.allclose(near.maps["height"][rows, cols], nearest, atol=1e-6)


def test_ignore_backfaces_passes_through_a_back_facing_layer(tmp_path):
    """A layer facing away from the low-poly above the real surface: baked by --hit
    first (and shown magenta by --debug-rays), skipped with --ignore-backfaces (green)
    and passed by the default --hit front, which then finds the real surface."""
    high = combine([_plane(0.01, up=False), _plane(-0.005)])
    settings = QUAD_SETTINGS.replace(debug_rays=True)
    plain = bake(unit_quad(), high, settings, hit="first", out_dir=tmp_path / "plain")
    skip = bake(unit_quad(), high, settings, ignore_backfaces=True, out_dir=tmp_path / "skip")
    default = bake(unit_quad(), high, QUAD_SETTINGS)
    for name in default.maps:
        assert np.array_equal(default.maps[name], skip.maps[name]), name
    assert default.stats["backface_hits"] == 0
    assert default.stats["rays_started_inside"] == default.stats["rays"]
    rows, cols, _, _ = _quad_texels(plain)
    assert np.allclose(plain.maps["height"][rows, cols], 0.01, atol=1e-6)
    assert np.allclose(plain.maps["normal-object"][rows, cols], [0, 0, -1], atol=1e-6)
    assert plain.stats["backface_hits"] == plain.stats["rays"]
    assert np.allclose(skip.maps["height"][rows, cols], -0.005, atol=1e-6)
    assert np.allclose(skip.maps["normal-object"][rows, cols], [0, 0, 1], atol=1e-6)
    assert skip.stats["backface_hits"] == 0
    n = plain.covered.size
    assert plain.stats["debug_rays"] == {"all_hit_backface": n}
    assert skip.stats["debug_rays"] == {"all_hit": n}
    for folder, colour in (("plain", (255, 0, 255)), ("skip", (0, 200, 0))):
        pixels, meta, is_float = read_image(tmp_path / folder / "mesh_rays.png")
        assert not is_float and pixels.dtype == np.uint8 and pixels.shape == (128, 128, 3)
        assert (pixels == colour).all()
        assert "magenta" in meta["bakecli:legend"]


# --- the miss policy ----------------------------------------------------------------------


def test_low_poly_far_from_high_poly_exits_1_and_suggests_distances(tmp_path):
    low = unit_quad()
    low.positions[:, 2] += 5.0
    write_mesh(low, tmp_path / "far_low.obj")
    write_mesh(_plane(0.0), tmp_path / "far_high.obj")
    run = subprocess.run(
        [str(BAKECLI), "bake", str(tmp_path / "far_low.obj"), str(tmp_path / "far_high.obj"),
         "-o", str(tmp_path / "out"), "--size", "64", "--samples", "1", "--debug-rays"],
        capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bakecli: error: ")
    assert "100.0% of rays missed" in lines[0]
    assert "--front" in lines[0] and "--rear" in lines[0]
    # no maps, but the debug map that shows the misses: all red
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "far_low_raylength.exr", "far_low_rays.png"]
    pixels, _, _ = read_image(tmp_path / "out" / "far_low_rays.png")
    assert (pixels == DEBUG_RAY_COLOURS[3]).all()


@pytest.mark.parametrize("x_hi, columns", [(0.95, 13), (0.995, 1)])
def test_max_miss_fails_above_the_limit(x_hi, columns):
    """A high-poly ending at x = x_hi: the texel columns right of it miss, 13 of 256
    (5.1%) or 1 of 256 (0.39%); --max-miss 0.01 fails the first and passes the second."""
    high = _plane(0.0, x_hi=x_hi, n=41)
    settings = QUAD_SETTINGS.replace(size=256, maps=("height",), max_miss=0.01)
    fraction = columns / 256
    if fraction > 0.01:
        with pytest.raises(BakeFailed, match=rf"{100 * fraction:.1f}% of rays missed.*--front"
                           ) as info:
            bake(unit_quad(), high, settings)
        assert info.value.stats["miss_fraction"] == fraction
    else:
        result = bake(unit_quad(), high, settings)
        assert result.stats["miss_fraction"] == fraction
        assert result.stats["texels_missed"] == 256 * columns
        assert not result.hit[:, -columns:].any() and result.hit[:, :-columns].all()


def test_percent_distances_are_fractions_of_the_diagonal(box):
    low, high, _, _ = box
    settings = BOX_SETTINGS.replace(size=128, maps=("height",))
    pct = bake(low, high, settings, front="2%", rear="3%")
    diag = pct.stats["bbox_diagonal"]
    assert diag == pytest.approx(2 * np.sqrt(3))
    assert pct.stats["front"] == pytest.approx(0.02 * diag, rel=1e-12)
    assert pct.stats["rear"] == pytest.approx(0.03 * diag, rel=1e-12)
    absolute = bake(low, high, settings, front=0.02 * diag, rear=0.03 * diag)
    default = bake(low, high, settings)  # the defaults are 2% and 2%
    assert default.stats["front"] == pytest.approx(0.02 * diag, rel=1e-12)
    assert np.allclose(pct.maps["height"], absolute.maps["height"], atol=1e-6)
    assert pct.stats["texels_missed"] == absolute.stats["texels_missed"] == 0


def test_a_small_miss_over_max_miss_is_not_shown_as_zero():
    """--max-miss 0 failing on a sliver of misses at the map's edge (under 0.1% of rays):
    the message gives the fraction to two figures and names the limit, not "0.0% of rays
    missed"."""
    edge = 1.0 - 0.6 / 1024  # the last column of texel centres (1 spp) lies beyond it
    settings = QUAD_SETTINGS.replace(size=1024, maps=("height",), max_miss=0.0)
    with pytest.raises(BakeFailed) as info:
        bake(unit_quad(), _plane(0.0, x_hi=edge, n=41), settings)
    pct = 100 * info.value.stats["miss_fraction"]
    assert 0 < pct < 0.1
    assert f"{pct:.2g}% of rays missed the high-poly, over --max-miss 0 " in str(info.value)
