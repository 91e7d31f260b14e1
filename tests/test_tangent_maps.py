"""Tangent-space maps against truth: decoded with independently built MikkTSpace frames.

Every decode here is the test's own: per-corner tangents from `corner_tangents` (checked
bit-exact against the MikkTSpace reference in test_tangents.py), texel -> (face,
barycentrics) by a plain per-face loop (not bakecli.rasterize), and the MikkTSpace pixel
shader ``n = normalize(t.x T + t.y B + t.z N)`` with N, T interpolated, not renormalised,
and B = sign * cross(N, T). So a baker that encodes in any other basis fails these tests.

- height field and bumpy sphere (512, samples 1): the decoded tangent map equals the
  object map texel by texel, and its mean error against the analytic normals is within
  0.1 deg of the object map's;
- a curved low-poly with a UV seam and a mirrored island (2048): decoded normals on the
  two sides of the seam agree within 0.5 deg;
- --y-down flips green exactly; --target presets write the documented flags;
- --export-tangents writes a GLB whose TANGENT attribute is the bake's frame.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from analytic import angle_deg, bumpy_sphere_pair, heightfield_pair
from click.testing import CliRunner

from bakecli import BakeSettings, bake
from bakecli.cli.main import cli
from bakecli.frames import low_frames, vertex_tangents
from bakecli.imagefile import read_image
from bakecli.mesh.glb import read_glb
from bakecli.mesh.meshio import MeshArrays, write_mesh
from bakecli.normals import averaged_normals, normalize
from bakecli.settings import TARGETS
from bakecli.tangents import corner_tangents

SIZE = 512

#: The engine table of docs/conventions/tangent-space.md: target -> (green convention, bitangent).
DOCUMENTED_TARGETS = {
    "blender": ("opengl-y-up", "per-pixel"),
    "gltf": ("opengl-y-up", "per-vertex"),
    "godot": ("opengl-y-up", "per-vertex"),
    "unity": ("opengl-y-up", "per-pixel"),
    "unreal": ("directx-y-down", "per-pixel"),
}


# ------------------------------------------------------------------------------------------
# the test's own reference decode
# ------------------------------------------------------------------------------------------


def reference_texels(low: MeshArrays, size: int):
    """Texel centres inside a UV triangle, found face by face: (rows, cols, face, b1, b2),
    the first face in file order winning on shared edges."""
    n = size
    owner = np.full((n, n), -1, np.int64)
    b1_img = np.zeros((n, n))
    b2_img = np.zeros((n, n))
    uv = low.uvs[low.faces]
    for f in range(len(low.faces)):
        # texel coordinates: x = u W, y = (1 - v) H; centres at integer + 0.5
        xy = np.stack([uv[f, :, 0] * n, (1.0 - uv[f, :, 1]) * n], axis=1)
        c0, c1 = int(np.floor(xy[:, 0].min())), int(np.ceil(xy[:, 0].max()))
        r0, r1 = int(np.floor(xy[:, 1].min())), int(np.ceil(xy[:, 1].max()))
        cols = np.arange(max(c0, 0), min(c1 + 1, n))
        rows = np.arange(max(r0, 0), min(r1 + 1, n))
        cc, rr = np.meshgrid(cols, rows)
        px, py = cc + 0.5 - xy[0, 0], rr + 0.5 - xy[0, 1]
        e1, e2 = xy[1] - xy[0], xy[2] - xy[0]
        det = e1[0] * e2[1] - e1[1] * e2[0]
        if abs(det) < 1e-12:
            continue
        b1 = (px * e2[1] - py * e2[0]) / det
        b2 = (e1[0] * py - e1[1] * px) / det
        inside = (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1) & (owner[rr, cc] < 0)
        owner[rr[inside], cc[inside]] = f
        b1_img[rr[inside], cc[inside]] = b1[inside]
        b2_img[rr[inside], cc[inside]] = b2[inside]
    rows, cols = np.nonzero(owner >= 0)
    return rows, cols, owner[rows, cols], b1_img[rows, cols], b2_img[rows, cols]


def lerp(corners: np.ndarray, face: np.ndarray, b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    c = corners[face].astype(np.float64)
    return (1 - b1 - b2)[:, None] * c[:, 0] + b1[:, None] * c[:, 1] + b2[:, None] * c[:, 2]


def reference_decode(t: np.ndarray, low: MeshArrays, face, b1, b2, *, y_down: bool = False,
                     ignore_sign: bool = False) -> np.ndarray:
    """MikkTSpace pixel-shader decode of tangent-space texels t (n, 3)."""
    normals = low.normals / np.linalg.norm(low.normals, axis=1, keepdims=True)
    tangents, signs = corner_tangents(low.positions[low.faces], normals[low.faces],
                                      low.uvs[low.faces])
    N = lerp(normals[low.faces], face, b1, b2)
    T = lerp(tangents, face, b1, b2)
    s = np.ones(len(face)) if ignore_sign else np.sign(lerp(signs[..., None], face, b1,
                                                            b2)[:, 0])
    B = s[:, None] * np.cross(N, T)
    ty = -t[:, 1:2] if y_down else t[:, 1:2]
    return normalize(t[:, 0:1] * T + ty * B + t[:, 2:3] * N)


# ------------------------------------------------------------------------------------------
# analytic cases: the tangent map is as good as the object map
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def heightfield_bake():
    low, high, _, normal = heightfield_pair()
    result = bake(low, high, BakeSettings(size=SIZE, samples=1,
                                          maps=("normal-object", "normal-tangent")))
    return result, normal


def test_heightfield_tangent_map_decodes_to_analytic_normals(heightfield_bake):
    result, normal = heightfield_bake
    rows, cols, face, b1, b2 = reference_texels(result.low, SIZE)
    keep = result.hit[rows, cols]
    rows, cols, face, b1, b2 = rows[keep], cols[keep], face[keep], b1[keep], b2[keep]
    assert len(rows) >= 0.999 * SIZE * SIZE
    decoded = reference_decode(result.maps["normal-tangent"][rows, cols], result.low,
                               face, b1, b2)
    obj = result.maps["normal-object"][rows, cols]
    truth = normal((cols + 0.5) / SIZE, 1.0 - (rows + 0.5) / SIZE)
    err_obj = angle_deg(obj, truth)
    err_tan = angle_deg(decoded, truth)
    assert angle_deg(decoded, obj).max() < 0.01  # same vector, texel by texel
    assert abs(err_tan.mean() - err_obj.mean()) < 0.1, (err_tan.mean(), err_obj.mean())
    assert err_tan.mean() < 0.05  # and both are accurate


@pytest.fixture(scope="module")
def sphere_bake():
    low, high, radius, normal = bumpy_sphere_pair()
    result = bake(low, high, BakeSettings(size=SIZE, samples=1,
                                          maps=("normal-object", "normal-tangent", "height")))
    return result, radius, normal


def test_bumpy_sphere_tangent_map_decodes_to_analytic_normals(sphere_bake):
    result, radius, normal = sphere_bake
    low = result.low  # unwrapped by the bake; its normals are the ones baked with
    rows, cols, face, b1, b2 = reference_texels(low, SIZE)
    keep = result.hit[rows, cols]
    rows, cols, face, b1, b2 = rows[keep], cols[keep], face[keep], b1[keep], b2[keep]
    assert len(rows) > 0.99 * result.covered.sum()
    decoded = reference_decode(result.maps["normal-tangent"][rows, cols], low, face, b1, b2)
    obj = result.maps["normal-object"][rows, cols]
    # truth: the analytic normal where the texel's ray met the bumpy sphere, i.e. at the
    # radial projection of P + height * ray_n onto r(d) = radius(d)
    p = lerp(low.positions[low.faces], face, b1, b2)
    ray_n = normalize(lerp(averaged_normals(low.positions, low.normals)[low.faces], face,
                           b1, b2))
    hit = p + result.maps["height"][rows, cols][:, None] * ray_n
    d = hit / np.linalg.norm(hit, axis=1, keepdims=True)
    truth = normal(d * radius(d)[:, None])
    err_obj = angle_deg(obj, truth)
    err_tan = angle_deg(decoded, truth)
    assert angle_deg(decoded, obj).max() < 0.01
    assert abs(err_tan.mean() - err_obj.mean()) < 0.1, (err_tan.mean(), err_obj.mean())
    assert err_tan.mean() < 0.5


# ------------------------------------------------------------------------------------------
# a UV seam and a mirrored island on a curved surface
# ------------------------------------------------------------------------------------------

CYL_R, BUMP_A, BUMP_K, BUMP_M, BUMP_PHASE = 0.5, 0.01, 6, 3.0 * np.pi, np.pi / 4


def _bump_radius(theta, z):
    return CYL_R + BUMP_A * np.sin(BUMP_K * theta + BUMP_PHASE) * np.cos(BUMP_M * z)


def _bump_normal(theta, z):
    """Outward unit normal of (r cos t, r sin t, z), r = _bump_radius(t, z)."""
    r = _bump_radius(theta, z)
    r_t = BUMP_A * BUMP_K * np.cos(BUMP_K * theta + BUMP_PHASE) * np.cos(BUMP_M * z)
    r_z = -BUMP_A * BUMP_M * np.sin(BUMP_K * theta + BUMP_PHASE) * np.sin(BUMP_M * z)
    c, s = np.cos(theta), np.sin(theta)
    d_theta = np.stack([r_t * c - r * s, r_t * s + r * c, np.zeros_like(r)], axis=-1)
    d_z = np.stack([r_z * c, r_z * s, np.ones_like(r)], axis=-1)
    return normalize(np.cross(d_theta, d_z).reshape(-1, 3)).reshape(d_z.shape)


def seam_cylinder(segments: int = 64) -> MeshArrays:
    """Open cylinder (radius 0.5, z in [0, 1]) in two UV islands: A = theta in [0, pi]
    with u growing with theta, B = theta in [pi, 2 pi] mirrored (u shrinking: bitangent
    sign -1). They meet in two seams, theta = 0 and theta = pi. Radial normals, equal on
    both sides of each seam; texels are square on the surface."""
    half = segments // 2
    pos, nrm, uv, faces = [], [], [], []
    for island in range(2):
        base = len(pos)
        for j in range(half + 1):
            th = 2 * np.pi * ((island * half + j) % segments) / segments
            u = 0.05 + 0.4 * j / half if island == 0 else 0.95 - 0.4 * j / half
            for z in (0.0, 1.0):
                pos.append([CYL_R * np.cos(th), CYL_R * np.sin(th), z])
                nrm.append([np.cos(th), np.sin(th), 0.0])
                uv.append([u, 0.1 + 0.255 * z])
        for j in range(half):
            a, b, c, d = (base + 2 * j, base + 2 * j + 2, base + 2 * j + 3, base + 2 * j + 1)
            faces += [[a, b, c], [a, c, d]]
    return MeshArrays(np.array(pos), np.array(faces), np.array(nrm), np.array(uv))


def bumpy_cylinder(n_theta: int = 720, n_z: int = 240) -> MeshArrays:
    """The high-poly: r = 0.5 + 0.01 sin(6 theta + pi/4) cos(3 pi z), z in [-0.1, 1.1]
    (past the low-poly's ends, so every ray hits), with its analytic vertex normals; the
    phase puts slopes in both u and v on the seams."""
    theta, z = np.meshgrid(np.linspace(0, 2 * np.pi, n_theta, endpoint=False),
                           np.linspace(-0.1, 1.1, n_z))
    r = _bump_radius(theta, z)
    pos = np.stack([r * np.cos(theta), r * np.sin(theta), z], axis=-1).reshape(-1, 3)
    idx = np.arange(n_z * n_theta).reshape(n_z, n_theta)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1].ravel(), nxt[:-1].ravel(), nxt[1:].ravel(), idx[1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return MeshArrays(pos, faces, _bump_normal(theta, z).reshape(-1, 3))


@pytest.fixture(scope="module")
def seam_bake():
    low = seam_cylinder()
    result = bake(low, bumpy_cylinder(), BakeSettings(size=2048, samples=1, padding=0,
                                                      maps=("normal-tangent",)))
    return low, result


def seam_pairs(low: MeshArrays, result, size: int):
    """Texels next to a seam on island A and the texel on island B at (almost) the same
    surface point: (decoded A, decoded B, distance) with decoded by `reference_decode`."""
    from scipy.spatial import cKDTree

    rows, cols, face, b1, b2 = reference_texels(low, size)
    keep = result.hit[rows, cols]
    rows, cols, face, b1, b2 = rows[keep], cols[keep], face[keep], b1[keep], b2[keep]
    p = lerp(low.positions[low.faces], face, b1, b2)
    theta = np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * np.pi)
    texel = np.pi * CYL_R / (0.4 * size)  # texel size on the surface
    island_a = face < len(low.faces) // 2
    dist_to_seam = CYL_R * np.minimum(np.minimum(theta, 2 * np.pi - theta),
                                      np.abs(theta - np.pi))
    near = np.flatnonzero(island_a & (dist_to_seam < texel))
    others = np.flatnonzero(~island_a)
    dist, j = cKDTree(p[others]).query(p[near])
    partner = others[j]
    ok = dist < 0.5 * texel
    tmap = result.maps["normal-tangent"][rows, cols]
    return near[ok], partner[ok], dist[ok], (tmap, face, b1, b2), texel


def test_mirrored_seam_has_no_visible_seam(seam_bake):
    low, result = seam_bake
    tangents, signs = corner_tangents(low.positions[low.faces], low.normals[low.faces],
                                      low.uvs[low.faces])
    half = len(low.faces) // 2
    assert (signs[:half] == 1).all() and (signs[half:] == -1).all()  # B is mirrored
    a, b, dist, (tmap, face, b1, b2), texel = seam_pairs(low, result, 2048)
    assert len(a) > 1000  # both seams, every row (2 seams x 522 rows)
    decoded = reference_decode(tmap, low, face, b1, b2)
    across = angle_deg(decoded[a], decoded[b])
    assert across.max() < 0.5, across.max()
    # the stored tangent-space values differ across the mirror (x flips): the test sees
    # the seam, and a decode that ignores the bitangent sign shows it
    assert angle_deg(tmap[a], tmap[b]).max() > 2.0
    naive = reference_decode(tmap, low, face, b1, b2, ignore_sign=True)
    assert angle_deg(naive[a], naive[b]).max() > 2.0


# ------------------------------------------------------------------------------------------
# conventions: --y-down, --target presets
# ------------------------------------------------------------------------------------------


def test_y_down_flips_green_exactly():
    low, high, _, _ = heightfield_pair(n=101)
    st = BakeSettings(size=64, samples=4, maps=("normal-tangent",))
    up = bake(low, high, st).maps["normal-tangent"]
    down = bake(low, high, st.replace(y_down=True)).maps["normal-tangent"]
    assert np.array_equal(down[..., 0], up[..., 0])
    assert np.array_equal(down[..., 1], -up[..., 1])
    assert np.array_equal(down[..., 2], up[..., 2])
    assert np.abs(up[..., 1]).max() > 0.1  # there is green to flip


@pytest.fixture(scope="module")
def tiny_pair(tmp_path_factory):
    """A unit quad low-poly and a bumpy height field high-poly as files."""
    folder = tmp_path_factory.mktemp("pair")
    low, high, _, _ = heightfield_pair(n=41)
    write_mesh(low, folder / "quad_low.obj")
    write_mesh(high, folder / "quad_high.obj")
    return folder


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_target_presets_write_documented_flags(tiny_pair, tmp_path, target):
    out = tmp_path / target
    res = CliRunner().invoke(cli, [
        "bake", str(tiny_pair / "quad_low.obj"), str(tiny_pair / "quad_high.obj"), "-o",
        str(out), "--size", "16", "--samples", "1", "--maps", "normal-tangent",
        "--target", target])
    assert res.exit_code == 0, res.output
    _, meta, _ = read_image(out / "quad_low_normal_tangent.exr")
    convention, bitangent = DOCUMENTED_TARGETS[target]
    assert meta["bakecli:convention"] == convention
    assert meta["bakecli:bitangent"] == bitangent
    basis = "mikktspace-blender" if target == "blender" else "mikktspace"
    assert meta["bakecli:tangent_basis"] == basis
    stored = json.loads(meta["bakecli:settings"])
    assert (stored["y_down"], stored["bitangent"]) == TARGETS[target]
    assert stored["tangent_basis"] == basis
    assert TARGETS[target] == (convention == "directx-y-down", bitangent)


def test_explicit_flags_override_the_target(tiny_pair, tmp_path):
    res = CliRunner().invoke(cli, [
        "bake", str(tiny_pair / "quad_low.obj"), str(tiny_pair / "quad_high.obj"), "-o",
        str(tmp_path), "--size", "16", "--samples", "1", "--maps", "normal-tangent",
        "--target", "unity", "--bitangent", "per-vertex"])
    assert res.exit_code == 0, res.output
    _, meta, _ = read_image(tmp_path / "quad_low_normal_tangent.exr")
    assert (meta["bakecli:convention"], meta["bakecli:bitangent"]) == ("opengl-y-up",
                                                                       "per-vertex")


# ------------------------------------------------------------------------------------------
# --export-tangents: the low-poly with the bake's frames, as glTF
# ------------------------------------------------------------------------------------------


def test_vertex_tangents_split_only_where_corners_disagree():
    # two triangles sharing the edge p1-p2 with equal UVs there, but opposite UV winding:
    # MikkTSpace puts them in different groups, so p1 and p2 get two tangents each
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    uv = np.array([[0, 0], [1, 0], [0, 1], [0, 0]], float)
    mesh = MeshArrays(p, np.array([[0, 1, 2], [1, 3, 2]]), np.tile([0.0, 0, 1], (4, 1)), uv)
    frames = low_frames(mesh)
    assert frames.sign[0, :, 0].tolist() == [1, 1, 1]
    assert frames.sign[1, :, 0].tolist() == [-1, -1, -1]
    split, tangents = vertex_tangents(mesh, frames)
    assert len(split.positions) == 6
    assert np.array_equal(split.positions[split.faces], mesh.positions[mesh.faces])
    assert np.array_equal(split.uvs[split.faces], mesh.uvs[mesh.faces])
    assert np.array_equal(tangents[split.faces][..., :3], frames.tangent)
    assert np.array_equal(tangents[split.faces][..., 3], frames.sign[..., 0])
    # a mesh whose corners agree keeps its vertices
    same, _ = vertex_tangents(MeshArrays(p, np.array([[0, 1, 2], [1, 3, 2]]),
                                         np.tile([0.0, 0, 1], (4, 1)), p[:, :2]))
    assert len(same.positions) == 4


def test_export_tangents_writes_the_bake_frames(tmp_path):
    low = seam_cylinder(16)
    low.path = str(tmp_path / "cyl_low.obj")
    high = bumpy_cylinder(180, 60)
    st = BakeSettings(size=64, samples=1, maps=("normal-tangent",),
                      export_tangents=True)
    result = bake(low, high, st, out_dir=tmp_path / "out")
    glb = tmp_path / "out" / "cyl_low_tangents.glb"
    assert str(glb) in result.files
    doc, arrays = read_glb(glb)
    prim = doc["meshes"][0]["primitives"][0]
    assert set(prim["attributes"]) == {"POSITION", "NORMAL", "TEXCOORD_0", "TANGENT"}
    assert doc["asset"]["version"] == "2.0"
    corners = arrays["indices"].reshape(-1, 3)
    frames = low_frames(result.low)
    tangent = arrays["TANGENT"][corners]
    assert np.abs(tangent[..., :3] - frames.tangent).max() == 0
    assert np.array_equal(tangent[..., 3], frames.sign[..., 0])
    assert np.abs(arrays["POSITION"][corners] - low.positions[low.faces]).max() < 1e-6
    assert np.abs(arrays["NORMAL"][corners] - frames.normal).max() == 0
    uv = arrays["TEXCOORD_0"][corners]  # glTF: origin top left, v flipped
    assert np.abs(uv[..., 0] - low.uvs[low.faces][..., 0]).max() < 1e-6
    assert np.abs(uv[..., 1] - (1 - low.uvs[low.faces][..., 1])).max() < 1e-6
    # glTF's bitangent formula reproduces the per-vertex bitangent of the bake
    bitangent = np.cross(arrays["NORMAL"], arrays["TANGENT"][:, :3]) * arrays["TANGENT"][:, 3:]
    assert np.abs(bitangent[corners] - frames.bitangent).max() < 1e-6

    import trimesh

    tm = trimesh.load(glb, process=False, force="mesh")
    assert np.array_equal(np.asarray(tm.faces), corners)
    assert np.abs(np.asarray(tm.vertices) - arrays["POSITION"]).max() == 0


def test_export_tangents_flag_on_the_command_line(tiny_pair, tmp_path):
    res = CliRunner().invoke(cli, [
        "bake", str(tiny_pair / "quad_low.obj"), str(tiny_pair / "quad_high.obj"), "-o",
        str(tmp_path), "--size", "16", "--samples", "1", "--maps", "normal-object",
        "--export-tangents"])
    assert res.exit_code == 0, res.output
    doc, arrays = read_glb(tmp_path / "quad_low_tangents.glb")
    assert len(arrays["POSITION"]) == 4  # the quad needs no split
    # uv = xy on the quad: T = +x, sign +1 everywhere
    assert np.allclose(arrays["TANGENT"], [1, 0, 0, 1])
