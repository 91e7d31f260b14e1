"""The texture and vertex-color maps: the high-poly's colours re-projected onto the low.

- low = high (the bumpy height field as both, the same UVs): the texture map gives the
  high's own texture back (smooth 256x256 sRGB texture, 4 samples: PSNR >= 40 dB over
  the covered texels; 1 sample, every texel at its centre: within 1 code), and the
  vertex-color map gives the high's own vertex colours back, against a slow reference
  that rasterises them over the UVs (barycentric in linear light at the texel centres).
- A low-poly plane with other UVs (a quarter turn and a scale) over a high plane with
  UVs = xy: each texel is the texture at its point, against a numpy bilinear reference.
- The texture is found in the mesh: a GLB's embedded baseColorTexture and an OBJ's
  map_Kd bake what --texture of the same image bakes; two materials with two textures
  each give their own; sRGB in, sRGB out (an 8-bit PNG code comes back as itself, the
  EXR holds its linear value).
- Hostile textures: a reference outside the mesh's folder, a missing --texture, an image
  that declares 16384^2 pixels (run under an address-space limit): exit 2, one line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from analytic import grid_mesh, heightfield_pair, unit_quad
from test_bad_input import assert_clean_failure

from bakecli import bake
from bakecli.imagefile import read_image, write_image
from bakecli.maps.codecs import linear_to_srgb, srgb_to_linear
from bakecli.mesh.meshio import MeshArrays, write_mesh


def psnr(a: np.ndarray, b: np.ndarray, top: float = 255.0) -> float:
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean())
    return 10 * np.log10(top * top / max(mse, 1e-20))


def smooth_texture(size: int, seed: int = 0) -> np.ndarray:
    """(size, size, 3) uint8: a few random low-frequency waves per channel, sRGB codes."""
    rng = np.random.default_rng(seed)
    c = (np.arange(size) + 0.5) / size
    u, v = np.meshgrid(c, 1 - c)
    out = np.zeros((size, size, 3))
    for ch in range(3):
        for _ in range(4):
            fx, fy = rng.integers(1, 4, 2)
            ph = rng.uniform(0, 2 * np.pi, 2)
            out[..., ch] += np.sin(2 * np.pi * fx * u + ph[0]) * np.cos(2 * np.pi * fy * v
                                                                      + ph[1])
    out = (out - out.min()) / (out.max() - out.min())
    return np.rint(out * 255).astype(np.uint8)


def same_pair(n: int = 81) -> tuple[MeshArrays, MeshArrays]:
    """The bumpy height field as both low and high, UVs = (x, y) mapped to [0, 1]."""
    _, high, _, _ = heightfield_pair(n=n)
    high.uvs = (high.positions[:, :2] + 0.1) / 1.2
    low = MeshArrays(high.positions, high.faces, high.normals, high.uvs)
    return low, high


@pytest.fixture
def texture(tmp_path) -> tuple[Path, np.ndarray]:
    tex = smooth_texture(256)
    path = tmp_path / "albedo.png"
    write_image(path, tex)
    return path, tex


def bake_png(low, high, tmp_path, name, size, samples, **kw) -> np.ndarray:
    res = bake(low, high, size=size, samples=samples, format="png", bit_depth=8,
               out_dir=tmp_path / name, padding=0, **kw)
    return read_image(res.files[0])[0], res


def test_low_equal_to_high_gives_the_texture_back(tmp_path, texture):
    path, tex = texture
    low, high = same_pair()
    got, res = bake_png(low, high, tmp_path, "t4", 256, 4, maps=("texture",),
                        texture=str(path))
    cov = res.covered
    value = psnr(got[cov], tex[cov])
    assert value >= 40, value
    got1, res1 = bake_png(low, high, tmp_path, "t1", 256, 1, maps=("texture",),
                          texture=str(path))
    diff = np.abs(got1.astype(int) - tex)[res1.covered]
    assert diff.max() <= 1, diff.max()
    meta = read_image(res.files[0])[1]
    assert meta["bakecli:colorspace"] == "sRGB" and "albedo.png" in meta[
        "bakecli:texture_source"]


def rasterised_vertex_colors(mesh: MeshArrays, size: int, offset=(0.5, 0.5)
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Slow reference: (linear RGB (H, W, 3), covered) of the mesh's sRGB vertex colours
    at one point of each texel (`offset` (x, y) in it, x along the row, y down the
    column: the bake's sample convention), barycentric over each UV triangle, in
    linear light."""
    j = np.arange(size)
    s, t = np.meshgrid((j + offset[0]) / size, 1 - (j + offset[1]) / size)
    pts = np.stack([s.ravel(), t.ravel()], 1)
    out = np.zeros((len(pts), 3))
    done = np.zeros(len(pts), bool)
    lin = srgb_to_linear(mesh.colors[:, :3])
    for f in mesh.faces:
        a, b, cc = mesh.uvs[f]
        m = np.array([b - a, cc - a]).T
        w = np.linalg.solve(m, (pts - a).T).T
        inside = (w >= -1e-9).all(1) & (w.sum(1) <= 1 + 1e-9) & ~done
        w0 = 1 - w[inside].sum(1)
        out[inside] = (w0[:, None] * lin[f[0]] + w[inside, :1] * lin[f[1]]
                       + w[inside, 1:] * lin[f[2]])
        done |= inside
    return out.reshape(size, size, 3), done.reshape(size, size)


def test_low_equal_to_high_gives_the_vertex_colours_back(tmp_path):
    low, high = same_pair(n=21)
    rng = np.random.default_rng(5)
    high.colors = np.c_[rng.uniform(0, 1, (len(high.positions), 3)),
                        np.ones(len(high.positions))]
    from bakecli.rasterize import sample_offsets

    size = 96
    got, res = bake_png(low, high, tmp_path, "vc", size, 4, maps=("vertex-color",))
    # the texel's value is the mean of its 4 samples' colours (in linear light)
    parts = [rasterised_vertex_colors(high, size, o) for o in sample_offsets(4)]
    want = np.mean([p[0] for p in parts], axis=0)
    covered = np.logical_and.reduce([p[1] for p in parts])
    want_codes = np.rint(linear_to_srgb(want) * 255)
    cov = covered & res.covered
    value = psnr(got[cov], want_codes[cov])
    assert value >= 40, value
    centre, covered1 = rasterised_vertex_colors(high, size)
    got1, _ = bake_png(low, high, tmp_path, "vc1", size, 1, maps=("vertex-color",))
    cov1 = covered1 & res.covered
    centre_codes = np.rint(linear_to_srgb(centre) * 255)
    assert np.abs(got1[cov1].astype(int) - centre_codes[cov1]).max() <= 1


def bilinear_reference(tex_linear: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """numpy bilinear lookup, repeat wrap, texel centres at (j + 0.5) / W."""
    h, w = tex_linear.shape[:2]
    x = s * w - 0.5
    y = (1 - t) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    ax, ay = (x - x0)[..., None], (y - y0)[..., None]
    x0, y0 = x0 % w, y0 % h
    x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    return ((1 - ax) * (1 - ay) * tex_linear[y0, x0] + ax * (1 - ay) * tex_linear[y0, x1]
            + (1 - ax) * ay * tex_linear[y1, x0] + ax * ay * tex_linear[y1, x1])


def test_the_kernels_bilinear_lookup_is_the_reference_everywhere():
    """`shading.texture_at` with the default sampler (the UV's place in its repeat taken
    first, no integer division) against the numpy reference with its modulo wrap: odd
    texture sizes, UVs far outside [0, 1], on whole numbers, on texel centres and
    edges, and a texture set of two textures (its offsets)."""
    from bakecli.shading import texture_at

    rng = np.random.default_rng(11)
    a = rng.random((5, 7, 3)).astype(np.float32)
    b = rng.random((3, 2, 3)).astype(np.float32)
    texels = np.concatenate([a.reshape(-1, 3), b.reshape(-1, 3)])
    table = np.array([[0, 7, 5, 0], [35, 2, 3, 0]], np.int64)
    xform = np.array([[1.0, 0, 0, 0, 1, 0, -np.inf, np.inf, -np.inf, np.inf]] * 2)
    st = np.concatenate([rng.uniform(-3, 4, (400, 2)),
                         np.array([[0, 0], [1, 1], [-1, 2], [0.5, 0.5], [1e-12, -1e-12],
                                   [-1e-17, 1 - 1e-17], [3.0, -2.0]]),
                         (np.arange(8)[:, None] + 0.5) / np.array([7, 5])])
    for ti, tex in ((0, a), (1, b)):
        want = bilinear_reference(tex.astype(np.float64), st[:, 0], st[:, 1])
        got = np.array([texture_at(texels, table, xform, ti, s, t) for s, t in st])
        np.testing.assert_allclose(got, want, atol=2e-6)


def sampler_reference(tex: np.ndarray, s: np.ndarray, t: np.ndarray, wrap: tuple[str, str],
                      nearest: bool) -> np.ndarray:
    """The slow, obvious lookup of GL's samplers: texel coordinates (j + 0.5) / W from the
    top, each integer index wrapped by its axis' mode (repeat: modulo; clamp: to the
    edge; mirror: period 2 W, the edge texel twice), bilinear or the texel the UV is in."""
    h, w = tex.shape[:2]

    def wrap_index(i, n, mode):
        if mode == "repeat":
            return i % n
        if mode == "clamp":
            return np.clip(i, 0, n - 1)
        m = i % (2 * n)
        return np.where(m < n, m, 2 * n - 1 - m)

    x, y = s * w, (1 - t) * h
    if nearest:
        return tex[wrap_index(np.floor(y).astype(int), h, wrap[1]),
                   wrap_index(np.floor(x).astype(int), w, wrap[0])]
    x, y = x - 0.5, y - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    ax, ay = (x - x0)[..., None], (y - y0)[..., None]
    xa, xb = wrap_index(x0, w, wrap[0]), wrap_index(x0 + 1, w, wrap[0])
    ya, yb = wrap_index(y0, h, wrap[1]), wrap_index(y0 + 1, h, wrap[1])
    return ((1 - ax) * (1 - ay) * tex[ya, xa] + ax * (1 - ay) * tex[ya, xb]
            + (1 - ax) * ay * tex[yb, xa] + ax * ay * tex[yb, xb])


@pytest.mark.parametrize("wrap", [("repeat", "repeat"), ("clamp", "clamp"),
                                  ("mirror", "mirror"), ("clamp", "mirror"),
                                  ("mirror", "repeat")])
@pytest.mark.parametrize("nearest", [False, True])
def test_every_sampler_reads_as_the_reference(wrap, nearest):
    """`shading.texture_at` for each wrap mode per axis, bilinear and nearest, with a UV
    transform, against `sampler_reference` (GL's index wraps) of the transformed UVs:
    random UVs in [-3, 4], whole numbers and texel centres, two textures of odd sizes
    laid out as `hightextures` lays them out (a mirrored axis doubled, a clamped one
    bounded)."""
    from bakecli.hightextures import _table_row, _xform_row, sampled_image
    from bakecli.mesh.textures import Sampler
    from bakecli.shading import texture_at

    rng = np.random.default_rng(5)
    images = [rng.random((5, 7, 3)).astype(np.float32),
              rng.random((3, 4, 3)).astype(np.float32)]
    transforms = [(0.8, -0.6, 0.25, 0.6, 0.8, -0.5), (1.0, 0, 0, 0, 1, 0)]  # a turn, none
    blocks, table, xform, first = [], [], [], 0
    for image, transform in zip(images, transforms, strict=True):
        sampler = Sampler(wrap, "nearest" if nearest else "linear", transform)
        laid = sampled_image(image, sampler)
        h, w = laid.shape[:2]
        blocks.append(laid.reshape(-1, 3))
        table.append(_table_row(first, w, h, sampler))
        xform.append(_xform_row(sampler, w, h))
        first += w * h
    texels = np.concatenate(blocks)
    table, xform = np.array(table, np.int64), np.array(xform)
    st = np.concatenate([rng.uniform(-3, 4, (500, 2)),
                         np.array([[0, 0], [1, 1], [-1, 2], [0.5, 0.5], [3.0, -2.0]]),
                         (np.arange(8)[:, None] + 0.5) / np.array([7, 5])])
    for ti, (tex, xf) in enumerate(zip(images, transforms, strict=True)):
        s = xf[0] * st[:, 0] + xf[1] * st[:, 1] + xf[2]
        t = xf[3] * st[:, 0] + xf[4] * st[:, 1] + xf[5]
        want = sampler_reference(tex.astype(np.float64), s, t, wrap, nearest)
        got = np.array([texture_at(texels, table, xform, ti, u, v) for u, v in st])
        # nearest: a UV within rounding of a texel edge may fall either side; every
        # other one reads the reference's texel
        h, w = tex.shape[:2]
        x, y = s * w, (1 - t) * h
        edge = ((np.abs(x - np.rint(x)) < 1e-9 * (1 + np.abs(x)))
                | (np.abs(y - np.rint(y)) < 1e-9 * (1 + np.abs(y))))
        close = np.isclose(got, want, atol=2e-6).all(axis=1)
        assert (close | (edge & nearest)).all(), (wrap, nearest, ti, (~close).sum())
        assert edge.mean() < 0.05


def test_a_low_poly_with_other_uvs_gets_the_texture_at_its_points(tmp_path, texture):
    from test_normal_transfer import high_plane, rotated_low

    path, tex = texture
    size = 128
    got, res = bake_png(rotated_low(), high_plane(), tmp_path, "rot", size, 1,
                        maps=("texture",), texture=str(path))
    c = (np.arange(size) + 0.5) / size
    s, t = np.meshgrid(c, 1 - c)
    x, y = 1 - (t - 0.1) / 0.8, (s - 0.1) / 0.8  # the low's point of each texel
    want = np.rint(linear_to_srgb(bilinear_reference(srgb_to_linear(tex / 255), x, y))
                   * 255)
    inner = res.covered & (x > 0.01) & (x < 0.99) & (y > 0.01) & (y < 0.99)
    assert np.abs(got[inner].astype(int) - want[inner]).max() <= 1
    assert psnr(got[inner], want[inner]) > 50


def plane_with_embedded_texture(png_path):
    """(the high plane, a glTF document of it whose image 0 is the PNG at `png_path`
    embedded in its buffer, the buffer's bytes); its materials are the caller's."""
    from test_normal_transfer import _plane_glb, high_plane

    plane = high_plane(9)
    doc, data = _plane_glb(plane, "unused.png", 1.0)
    png = png_path.read_bytes()
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(data), "byteLength": len(png)})
    data += png
    doc["buffers"][0]["byteLength"] = len(data)
    doc["images"] = [{"bufferView": len(doc["bufferViews"]) - 1, "mimeType": "image/png"}]
    return plane, doc, data


def test_the_mesh_names_its_textures(tmp_path, texture):
    """A GLB with the texture embedded and an OBJ whose MTL names it bake what
    --texture bakes; two materials, two textures."""
    from test_gltf_reader import glb_bytes

    path, tex = texture
    plane, doc, data = plane_with_embedded_texture(path)
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0}}}]
    glb = tmp_path / "high.glb"
    glb.write_bytes(glb_bytes(doc, data))
    reference, _ = bake_png(unit_quad(), plane, tmp_path, "ref", 64, 4, maps=("texture",),
                            texture=str(path))
    from_glb, _ = bake_png(unit_quad(), str(glb), tmp_path, "glb", 64, 4, maps=("texture",))
    assert np.array_equal(from_glb, reference)
    obj = write_mesh(plane, tmp_path / "high.obj")
    obj.write_text("mtllib high.mtl\nusemtl m\n" + obj.read_text())
    (tmp_path / "high.mtl").write_text("newmtl m\nmap_Kd albedo.png\n")
    from_obj, _ = bake_png(unit_quad(), str(obj), tmp_path, "obj", 64, 4, maps=("texture",))
    assert np.array_equal(from_obj, reference)
    # two materials: the left half red, the right half blue (solid 4x4 textures)
    write_image(tmp_path / "red.png", np.tile(np.uint8([200, 30, 40]), (4, 4, 1)))
    write_image(tmp_path / "blue.png", np.tile(np.uint8([20, 60, 210]), (4, 4, 1)))
    x = plane.positions[plane.faces][:, :, 0].mean(1)
    lines = [ln for ln in obj.read_text().splitlines() if not ln.startswith(("f ", "usemtl"))]
    faces = [f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in plane.faces + 1]
    lines += ["usemtl left"] + [f for f, xx in zip(faces, x, strict=True) if xx < 0.5]
    lines += ["usemtl right"] + [f for f, xx in zip(faces, x, strict=True) if xx >= 0.5]
    obj.write_text("\n".join(lines) + "\n")
    (tmp_path / "high.mtl").write_text("newmtl left\nmap_Kd red.png\nnewmtl right\n"
                                       "map_Kd blue.png\n")
    two, res = bake_png(unit_quad(), str(obj), tmp_path, "two", 32, 1, maps=("texture",))
    c = (np.arange(32) + 0.5) / 32
    tx = np.meshgrid(c, c)[0]
    assert (two[tx < 0.45] == [200, 30, 40]).all()
    assert (two[tx > 0.55] == [20, 60, 210]).all()


def test_gltf_base_color_factor_multiplies_or_stands_alone(tmp_path, texture):
    """glTF's base colour is baseColorFactor x baseColorTexture, in linear light: the
    map of a textured material with a factor is the texture's map times the factor;
    a material with a factor and no texture (and a mesh without UVs) bakes that colour
    everywhere, where before it baked black."""
    from test_gltf_reader import glb_bytes
    from test_normal_transfer import _plane_glb, high_plane

    path, _ = texture
    plane, doc, data = plane_with_embedded_texture(path)
    factor = [0.5, 1.0, 0.25, 0.7]  # alpha is not baked
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0}, "baseColorFactor": factor}}]
    glb = tmp_path / "high.glb"
    glb.write_bytes(glb_bytes(doc, data))
    opts = dict(size=64, samples=4, maps=("texture",), bit_depth=32, padding=0)
    ref = bake(unit_quad(), plane, texture=str(path), out_dir=tmp_path / "ref", **opts)
    got = bake(unit_quad(), str(glb), out_dir=tmp_path / "glb", **opts)
    a = read_image(ref.files[0])[0]
    b = read_image(got.files[0])[0]
    cov = ref.covered
    np.testing.assert_allclose(b[cov], a[cov] * np.float32(factor[:3]), rtol=1e-6,
                               atol=1e-7)
    assert "baseColorFactor" not in read_image(ref.files[0])[1]["bakecli:texture_source"]
    assert "0.25" in read_image(got.files[0])[1]["bakecli:texture_source"]

    doc, data = _plane_glb(high_plane(9), "unused.png", 1.0)  # its UVs then dropped
    doc.pop("images", None)
    doc.pop("textures", None)
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {
        "baseColorFactor": [0.2, 0.4, 0.6, 1.0]}}]
    for prim in doc["meshes"][0]["primitives"]:
        prim["attributes"].pop("TEXCOORD_0", None)
    (tmp_path / "solid.glb").write_bytes(glb_bytes(doc, data))
    solid = bake(unit_quad(), str(tmp_path / "solid.glb"), out_dir=tmp_path / "solid",
                 **opts)
    values = read_image(solid.files[0])[0][solid.covered]
    np.testing.assert_allclose(values, np.broadcast_to([0.2, 0.4, 0.6], values.shape),
                               rtol=1e-6)
    # an explicit white factor is a colour too (white), not "no colour"
    doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [1, 1, 1, 1]
    (tmp_path / "white.glb").write_bytes(glb_bytes(doc, data))
    white = bake(unit_quad(), str(tmp_path / "white.glb"), out_dir=tmp_path / "white",
                 **opts)
    assert (read_image(white.files[0])[0][white.covered] == 1.0).all()


def test_srgb_in_srgb_out(tmp_path):
    code = np.uint8([10, 128, 240])
    tex = tmp_path / "c.png"
    write_image(tex, np.tile(code, (8, 8, 1)))
    low, high = unit_quad(), unit_quad()
    png, _ = bake_png(low, high, tmp_path, "png", 16, 4, maps=("texture",), texture=str(tex))
    assert (png == code).all()
    res = bake(low, high, size=16, samples=4, maps=("texture",), texture=str(tex),
               out_dir=tmp_path / "exr")
    exr, meta, _ = read_image(res.files[0])
    assert meta["bakecli:colorspace"] == "linear"
    # an EXR bake without --bit-depth stores colour maps as half (Codec.exr_bits)
    from bakecli.imagefile import read_header

    assert read_header(res.files[0]).stored == "half"
    np.testing.assert_allclose(exr[4, 4], srgb_to_linear(code / 255), rtol=2.5e-4)
    assert (np.rint(linear_to_srgb(exr) * 255) == code).all()
    full = bake(low, high, size=16, samples=4, maps=("texture",), texture=str(tex),
                out_dir=tmp_path / "exr32", bit_depth=32)
    assert read_header(full.files[0]).stored == "float"
    np.testing.assert_allclose(read_image(full.files[0])[0][4, 4],
                               srgb_to_linear(code / 255), rtol=1e-5)
    from bakecli.mapfile import read_map

    np.testing.assert_allclose(read_map(res.files[0]).values[4, 4],
                               read_map(tmp_path / "png" / "mesh_texture.png").values[4, 4],
                               atol=2e-3)


def test_an_exr_bake_without_a_depth_keeps_none():
    """bit_depth None, 0 or False with EXR: each kind's own depth, recorded as null."""
    from bakecli import BakeSettings
    from bakecli.plan import make_plan

    for given in (None, 0, False):
        s = BakeSettings(bit_depth=given, maps=("normal-tangent", "texture"))
        assert s.bit_depth is None and '"bit_depth":null' in s.to_json()
        enc = make_plan(s, np.eye(3), ()).encoding
        assert (enc.depth_of("normal-tangent"), enc.depth_of("texture")) == (32, 16)
    assert BakeSettings(format="png").bit_depth == 16
    assert BakeSettings(bit_depth=32).bit_depth == 32


def test_half_holds_every_8_bit_srgb_code():
    """Why colour maps default to half in EXR: the linear value of every 8-bit sRGB code,
    rounded to half, encodes back to that code, so half loses nothing of an 8-bit colour
    (a 16-bit code comes back within 10 of 65535: half is coarser than 16-bit sRGB,
    and `--bit-depth 32` keeps float)."""
    codes = np.arange(256) / 255
    half = srgb_to_linear(codes).astype(np.float16).astype(np.float64)
    assert np.array_equal(np.rint(linear_to_srgb(half) * 255), np.arange(256))
    codes16 = np.arange(65536) / 65535
    half16 = srgb_to_linear(codes16).astype(np.float16).astype(np.float64)
    assert np.abs(np.rint(linear_to_srgb(half16) * 65535) - np.arange(65536)).max() <= 10


def test_hostile_textures_are_refused(tmp_path):
    from test_hostile_images import png_bomb, run_limited

    low = write_mesh(unit_quad(), tmp_path / "low.obj")
    x, y, faces = grid_mesh(5, -0.1, 1.1)
    high = MeshArrays(np.stack([x, y, np.zeros_like(x)], 1), faces,
                      uvs=np.stack([x, y], 1))
    sub = tmp_path / "asset"
    obj = write_mesh(high, sub / "high.obj") if sub.mkdir() is None else None
    obj.write_text("mtllib high.mtl\nusemtl m\n" + obj.read_text())
    (tmp_path / "secret.png").write_bytes(b"\x89PNG")
    (sub / "high.mtl").write_text("newmtl m\nmap_Kd ../secret.png\n")
    out = tmp_path / "out"
    base = ["bake", low, obj, "-o", out, "--size", "16", "--samples", "1", "--maps",
            "texture"]
    code, _, err, *_ = run_limited(*base)
    proc = _completed(code, err)
    assert_clean_failure(proc, 2, "outside the mesh's folder", "high.mtl")
    code, _, err, *_ = run_limited(*base, "--texture", tmp_path / "none.png")
    assert_clean_failure(_completed(code, err), 2, "none.png")
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_bomb())
    code, _, err, *_ = run_limited(*base, "--texture", bomb)
    assert_clean_failure(_completed(code, err), 2, "bomb.png", "memory")
    assert not out.exists() or not any(out.iterdir())


def _completed(code: int, err: str):
    import subprocess

    return subprocess.CompletedProcess([], code, "", err)


def test_preview_takes_its_albedo_from_a_colour_map(tmp_path):
    """`bakecli preview --color-map` on a baked texture map of one solid colour: the
    object's pixels take that colour's hue (red over green and blue), where the plain
    preview is grey."""
    import subprocess
    import sys

    tex = tmp_path / "red.png"
    write_image(tex, np.tile(np.uint8([230, 20, 20]), (8, 8, 1)))
    low = write_mesh(unit_quad(), tmp_path / "low.obj")
    res = bake(str(low), str(low), size=32, samples=1, maps=("texture", "normal-tangent"),
               texture=str(tex), out_dir=tmp_path / "maps")
    texture_map, normal_map = res.files
    images = {}
    for name, extra in (("plain", []), ("color", ["--color-map", texture_map])):
        out = tmp_path / f"{name}.png"
        subprocess.run([sys.executable, "-m", "bakecli.cli.main", "preview", str(low),
                        "--normal-map", normal_map, "--mode", "normal", "-o", str(out),
                        "--size", "64", *extra], check=True, capture_output=True)
        images[name] = read_image(out)[0][..., :3].astype(float)
    plain = images["plain"]
    obj = np.abs(plain - plain[0, 0]).sum(axis=2) > 30  # not the background
    assert obj.sum() > 200
    pictures = {name: px[obj].mean(axis=0) for name, px in images.items()}
    r, g, b = pictures["color"]
    assert r > 3 * g and r > 3 * b, pictures
    pr, pg, pb = pictures["plain"]
    assert abs(pr - pg) < 10 and abs(pg - pb) < 10, pictures


def test_check_compares_colour_maps(tmp_path, texture):
    """`compare_maps` (bakecli check) on two texture maps: the PNG and the EXR of one bake
    agree (the PNG's 8-bit sRGB rounding only), a bake of another texture does not."""
    from bakecli.compare import compare_maps, load_map

    path, tex = texture
    other = tmp_path / "other.png"
    write_image(other, np.ascontiguousarray(tex[::-1]))
    low, high = same_pair(n=21)
    files = {}
    for name, fmt, source in (("png", "png", path), ("exr", "exr", path),
                              ("other", "exr", other)):
        res = bake(low, high, size=64, samples=1, maps=("texture",), format=fmt,
                   texture=str(source), out_dir=tmp_path / name)
        files[name] = load_map(res.files[0])
    same = compare_maps(files["png"], files["exr"])
    assert same.ok and same.stats["units"] == "linear RGB", same.stats
    assert same.stats["max"] < 0.01
    differ = compare_maps(files["other"], files["exr"])
    assert not differ.ok and differ.stats["p99"] > 0.1, differ.stats


def test_the_gltf_transform_composes_as_the_spec_example_reads():
    """KHR_texture_transform's own example (offset [0, 1], rotation pi/2, scale 0.5:
    "only the lower left quadrant of the source image, rotated clockwise 90 degrees")
    maps the unit square onto glTF's lower left quadrant, u in [0, 0.5], v (down) in
    [0.5, 1], corners turned: the rotation's direction is the spec's, not its mirror."""
    from bakecli.mesh.textures import _gltf_uv_transform

    m, tex_coord = _gltf_uv_transform({"index": 0, "extensions": {"KHR_texture_transform": {
        "offset": [0, 1], "rotation": 1.57079632679, "scale": [0.5, 0.5]}}})
    assert tex_coord == 0

    def gltf_uv(u, v):  # through bakecli's space (t = 1 - v) and back
        s, t = u, 1 - v
        return m[0] * s + m[1] * t + m[2], 1 - (m[3] * s + m[4] * t + m[5])

    got = np.array([gltf_uv(u, v) for u, v in [(0, 0), (1, 0), (1, 1), (0, 1)]])
    np.testing.assert_allclose(got, [[0, 1], [0, 0.5], [0.5, 0.5], [0.5, 1]], atol=1e-9)
    # the extension's texCoord overrides the textureInfo's
    assert _gltf_uv_transform({"index": 0, "texCoord": 0, "extensions": {
        "KHR_texture_transform": {"texCoord": 1}}})[1] == 1


def gltf_reference_colors(tex_linear, s, t, transform, wrap):
    """The colour a glTF renderer reads at bakecli UV (s, t) (v up): u = s, v = 1 - t, then
    KHR_texture_transform as written out in the glTF reference viewer's shader (T R S,
    R = [[cos, sin], [-sin, cos]] in glTF's v-down space), then the sampler's wraps."""
    ox, oy, r, sx, sy = transform
    u, v = s * sx, (1 - t) * sy
    u, v = np.cos(r) * u + np.sin(r) * v + ox, -np.sin(r) * u + np.cos(r) * v + oy
    return sampler_reference(tex_linear, u, 1 - v, wrap, False)


@pytest.mark.parametrize("image", ["embedded", "beside"])
def test_a_gltf_texture_is_read_through_its_sampler_and_transform(tmp_path, texture, image):
    """A GLB high whose baseColorTexture has a KHR_texture_transform (offset, rotation,
    scale) and a sampler that clamps s and mirrors t bakes, texel by texel, what the
    reference reads at the texel's point; the map records the sampler. The same file
    without them bakes what --texture bakes (repeat, identity). The image embedded in
    the GLB's buffer, or a file beside it (``"uri"``: the common .gltf layout, whose
    sampler and transform were once dropped)."""
    from test_gltf_reader import glb_bytes

    path, tex = texture
    _, doc, data = plane_with_embedded_texture(path)
    if image == "beside":
        doc["images"] = [{"uri": path.name}]
    transform = (0.1, -0.2, 0.3, 1.5, 0.7)
    doc["samplers"] = [{"wrapS": 33071, "wrapT": 33648}]
    doc["textures"] = [{"source": 0, "sampler": 0}]
    doc["extensionsUsed"] = ["KHR_texture_transform"]
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {"baseColorTexture": {
        "index": 0, "extensions": {"KHR_texture_transform": {
            "offset": list(transform[:2]), "rotation": transform[2],
            "scale": list(transform[3:])}}}}}]
    glb = tmp_path / "high.glb"
    glb.write_bytes(glb_bytes(doc, data))
    size = 64
    got, res = bake_png(unit_quad(), str(glb), tmp_path, "tt", size, 1, maps=("texture",))
    c = (np.arange(size) + 0.5) / size
    s, t = np.meshgrid(c, 1 - c)  # the unit quad's UV = the high plane's UV = (x, y)
    want = np.rint(linear_to_srgb(gltf_reference_colors(
        srgb_to_linear(tex / 255), s, t, transform, ("clamp", "mirror"))) * 255)
    assert res.covered.all()
    assert np.abs(got.astype(int) - want).max() <= 1
    assert psnr(got, want) > 50
    recorded = read_image(res.files[0])[1]["bakecli:texture_filter"]
    assert "clamp/mirror" in recorded and "uv transform" in recorded
    # without sampler and transform: what --texture bakes
    doc["samplers"], doc["textures"] = [], [{"source": 0}]
    doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    glb.write_bytes(glb_bytes(doc, data))
    plain, _ = bake_png(unit_quad(), str(glb), tmp_path, "plain", size, 1, maps=("texture",))
    named, _ = bake_png(unit_quad(), str(glb), tmp_path, "named", size, 1,
                        maps=("texture",), texture=str(path))
    assert np.array_equal(plain, named)


def test_mtl_map_options_clamp_scale_and_offset(tmp_path, texture):
    """``map_Kd -clamp on -s 2 1.5 1 -o 0.25 -0.1 0 albedo.png`` reads the texture at
    uv * s + o, clamped (as Blender's importer maps -s and -o); one-value -s and -o
    leave the file name whole."""
    from bakecli.mesh.textures import mtl_textures

    path, tex = texture
    plane = unit_quad()
    obj = write_mesh(plane, tmp_path / "high.obj")
    obj.write_text("mtllib high.mtl\nusemtl m\n" + obj.read_text())
    mtl = tmp_path / "high.mtl"
    mtl.write_text("newmtl m\nmap_Kd -clamp on -s 2 1.5 1 -o 0.25 -0.1 0 albedo.png\n")
    size = 64
    got, res = bake_png(unit_quad(), str(obj), tmp_path, "mtl", size, 1, maps=("texture",))
    c = (np.arange(size) + 0.5) / size
    s, t = np.meshgrid(c, 1 - c)
    want = np.rint(linear_to_srgb(sampler_reference(
        srgb_to_linear(tex / 255), s * 2 + 0.25, t * 1.5 - 0.1, ("clamp", "clamp"), False))
        * 255)
    assert np.abs(got.astype(int) - want)[res.covered].max() <= 1
    mtl.write_text("newmtl m\nmap_Kd -s 2 -o 0.5 albedo.png\n")
    ref = mtl_textures(mtl)["m"].base_color
    assert ref.reference == "albedo.png" and ref.problem is None
    assert ref.sampler.transform == (2.0, 0.0, 0.5, 0.0, 1.0, 0.0)


def test_a_webp_texture_is_read_and_a_ktx2_one_refused_by_name(tmp_path, texture):
    """EXT_texture_webp: the WebP source is read before the texture's PNG fallback (a
    solid red image here), and bakes what --texture of the WebP bakes; a texture whose
    only image is KHR_texture_basisu (KTX2) is refused naming the format, exit 2."""
    from test_gltf_reader import glb_bytes

    from bakecli.errors import InputError

    path, tex = texture
    import OpenImageIO as oiio

    webp = tmp_path / "albedo.webp"  # lossy, so not through write_image's read-back
    out = oiio.ImageOutput.create(str(webp))
    assert out.open(str(webp), oiio.ImageSpec(tex.shape[1], tex.shape[0], 3, "uint8"))
    assert out.write_image(tex) and out.close()
    write_image(tmp_path / "red.png", np.tile(np.uint8([255, 0, 0]), (4, 4, 1)))
    _, doc, data = plane_with_embedded_texture(path)
    doc["images"] = [{"uri": "red.png"}, {"uri": "albedo.webp"}]
    doc["textures"] = [{"source": 0, "extensions": {"EXT_texture_webp": {"source": 1}}}]
    doc["extensionsUsed"] = ["EXT_texture_webp"]
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0}}}]
    glb = tmp_path / "high.glb"
    glb.write_bytes(glb_bytes(doc, data))
    got, _ = bake_png(unit_quad(), str(glb), tmp_path, "webp", 32, 1, maps=("texture",))
    named, _ = bake_png(unit_quad(), str(glb), tmp_path, "named", 32, 1, maps=("texture",),
                        texture=str(webp))
    assert np.array_equal(got, named) and got[..., 1].mean() > 20  # not the red fallback
    doc["textures"] = [{"extensions": {"KHR_texture_basisu": {"source": 1}}}]
    glb.write_bytes(glb_bytes(doc, data))
    with pytest.raises(InputError, match="KTX2"):
        bake(unit_quad(), str(glb), size=32, maps=("texture",))


def test_the_code_tables_give_the_sRGB_decode_itself():
    """`codecs.srgb_codes_to_linear` (the id map's and 8-bit vertex colours' table) and
    `srgb_to_linear_of_colors` equal `srgb_to_linear` value for value: every 8-bit and
    16-bit code, and colours that are not 8-bit codes (which take the formula)."""
    from bakecli.maps.codecs import srgb_codes_to_linear, srgb_to_linear, srgb_to_linear_of_colors

    for top in (255, 65535):
        codes = np.arange(top + 1)
        assert np.array_equal(srgb_codes_to_linear(codes, top), srgb_to_linear(codes / top))
    c = np.random.default_rng(1).integers(0, 256, (50, 3)) / 255.0
    assert np.array_equal(srgb_to_linear_of_colors(c), srgb_to_linear(c))
    c[3, 1] = 0.123456
    assert np.array_equal(srgb_to_linear_of_colors(c), srgb_to_linear(c))
    # whole codes outside [0, 255] (an OBJ's ``v x y z 2 0 1``, loaded as written) take
    # the formula: they once indexed past the table (IndexError) or wrapped (-1 -> 255)
    for c in (np.array([[2.0, 0.0, 1.0]]), np.array([[-1 / 255, 0.0, 1.0]])):
        assert np.array_equal(srgb_to_linear_of_colors(c), srgb_to_linear(c))


def test_a_colour_texture_mapped_with_texcoord_1_reads_the_second_uv_set(tmp_path, texture,
                                                                       caplog):
    """A GLB high plane with TEXCOORD_0 = (x, y) and TEXCOORD_1 = (0.2 + 0.6 y, 0.9 - 0.7 x)
    (v up): a baseColorTexture with texCoord 1 bakes the texture at the second set, texel by
    texel (the same with the set named by KHR_texture_transform's texCoord); a normal map
    mapped with set 1 is left out with a warning naming the set (its tangents come from
    set 0)."""
    import logging

    from test_gltf_reader import glb_bytes
    from test_normal_transfer import _plane_glb

    path, tex = texture
    plane = unit_quad()
    doc, data = _plane_glb(plane, "albedo.png", 1.0)
    x, y = plane.positions[:, 0], plane.positions[:, 1]
    uv1 = np.stack([0.2 + 0.6 * y, 1 - (0.9 - 0.7 * x)], 1).astype(np.float32)  # glTF v down
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(data),
                               "byteLength": uv1.nbytes})
    data += uv1.tobytes()
    doc["buffers"][0]["byteLength"] = len(data)
    doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1,
                             "componentType": 5126, "count": len(uv1), "type": "VEC2"})
    doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = len(doc["accessors"]) - 1
    size = 48
    c = (np.arange(size) + 0.5) / size
    s, t = np.meshgrid(c, 1 - c)
    want = np.rint(linear_to_srgb(bilinear_reference(srgb_to_linear(tex / 255),
                                                     0.2 + 0.6 * t, 0.9 - 0.7 * s)) * 255)
    glb = tmp_path / "high.glb"
    for info in ({"index": 0, "texCoord": 1},
                 {"index": 0, "extensions": {"KHR_texture_transform": {"texCoord": 1}}}):
        doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {"baseColorTexture": info}}]
        glb.write_bytes(glb_bytes(doc, data))
        got, res = bake_png(unit_quad(), str(glb), tmp_path, "uv1", size, 1,
                            maps=("texture",))
        assert np.abs(got.astype(int) - want)[res.covered].max() <= 1
        assert "UV set 1" in read_image(res.files[0])[1]["bakecli:texture_filter"]
    doc["materials"] = [{"name": "m", "normalTexture": {"index": 0, "texCoord": 1}}]
    glb.write_bytes(glb_bytes(doc, data))
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        res = bake(unit_quad(), str(glb), size=32, maps=("normal-tangent",))
    assert "mapped with UV set 1; bakecli reads TEXCOORD_0" in caplog.text
    assert "high_normal_map" not in res.recorded.get("normal-tangent", {})


@pytest.mark.parametrize("suffix", [".fbx", ".usda"])
def test_an_fbx_or_usd_high_poly_brings_its_textures(tmp_path, suffix):
    """Blender's FBX and USD of a plate whose material names a base colour texture and a
    normal map by relative path (tests/data/scenes/textured/, made by
    tests_blender/blender_export.py; the USD's a UsdPreviewSurface): the texture map
    bakes what --texture of that PNG bakes, the normal maps what --high-normal-map of
    that PNG bakes (and not the flat plate), and the depfile inputs list both
    textures."""
    scenes = Path(__file__).parent / "data" / "scenes" / "textured"
    for name in ("textured_high" + suffix, "albedo.png", "normal.png"):
        (tmp_path / name).write_bytes((scenes / name).read_bytes())
    high = str(tmp_path / ("textured_high" + suffix))
    common = dict(size=32, samples=1, padding=0)
    own = bake(high, high, maps=("texture", "normal-tangent"), **common)
    named = bake(high, high, maps=("texture", "normal-tangent"),
                 texture=str(tmp_path / "albedo.png"),
                 high_normal_map=str(tmp_path / "normal.png"), **common)
    flat = bake(high, high, maps=("normal-tangent",), high_normal_map="off", **common)
    assert own.covered.mean() > 0.9
    for name in ("texture", "normal-tangent"):
        assert np.array_equal(own.maps[name], named.maps[name]), name
    detail = np.abs(own.maps["normal-tangent"] - flat.maps["normal-tangent"])[own.covered]
    assert detail.max() > 0.1
    assert own.recorded["texture"]["texture_source"] == ["albedo.png"]
    assert {str(tmp_path / "albedo.png"), str(tmp_path / "normal.png")} <= {
        str(p) for p in own.inputs}


def test_a_mirrored_texture_the_memory_cannot_lay_out_is_refused(tmp_path, texture,
                                                                 monkeypatch):
    """The doubled image of a mirrored repeat is counted against the memory before it is
    made: with too little left for it (the memory check stubbed to refuse that much) the
    bake is refused naming the texture; a repeating sampler of the same image needs no
    copy."""
    from test_gltf_reader import glb_bytes

    from bakecli import imagefile
    from bakecli.errors import InputError

    path, _ = texture
    _, doc, data = plane_with_embedded_texture(path)
    doc["samplers"] = [{"wrapS": 33648, "wrapT": 33648}]
    doc["textures"] = [{"source": 0, "sampler": 0}]
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0}}}]
    glb = tmp_path / "high.glb"
    glb.write_bytes(glb_bytes(doc, data))
    layout = 4 * 256 * 256 * 3 * 4  # four float32 RGB copies of the 256^2 texture
    monkeypatch.setattr(imagefile, "memory_problem",
                        lambda need: "too little" if need == layout else None)
    with pytest.raises(InputError, match="mirrored repeat needs"):
        bake(unit_quad(), str(glb), size=16, maps=("texture",))
    doc["samplers"] = [{"wrapS": 10497, "wrapT": 10497}]
    glb.write_bytes(glb_bytes(doc, data))
    bake(unit_quad(), str(glb), size=16, maps=("texture",))


@pytest.mark.parametrize("name", ["embedded_high.fbx", "textured_high.usdz"])
def test_a_high_poly_with_its_textures_inside_reads_them(tmp_path, name):
    """The textured plate's FBX with its textures embedded (Blender's "embed textures")
    and its usdz package, each alone in its folder: the texture map and the normal-map
    transfer bake what --texture / --high-normal-map of the original PNGs bake."""
    scenes = Path(__file__).parent / "data" / "scenes" / "textured"
    alone, pngs = tmp_path / "alone", tmp_path / "pngs"
    alone.mkdir()
    pngs.mkdir()
    (alone / name).write_bytes((scenes / name).read_bytes())
    for png in ("albedo.png", "normal.png"):
        (pngs / png).write_bytes((scenes / png).read_bytes())
    high = str(alone / name)
    common = dict(size=32, samples=1, padding=0, maps=("texture", "normal-tangent"))
    own = bake(high, high, **common)
    named = bake(high, high, texture=str(pngs / "albedo.png"),
                 high_normal_map=str(pngs / "normal.png"), **common)
    assert own.covered.mean() > 0.9
    for kind in ("texture", "normal-tangent"):
        assert np.array_equal(own.maps[kind], named.maps[kind]), kind
    assert ("embedded" if name.endswith(".fbx") else "in the package") in own.recorded[
        "texture"]["texture_source"][0]


def test_obj_vertex_colours_beyond_one_bake(tmp_path):
    """An OBJ high whose ``v x y z r g b`` colours are whole numbers above 1 bakes its
    vertex-color map (the values clipped to 1 in the PNG), not an internal error."""
    low = unit_quad()
    obj = write_mesh(low, tmp_path / "high.obj")
    text = obj.read_text().splitlines()
    colors = iter(["2 0 0", "0 2 0", "0 0 2", "1 1 1"])
    obj.write_text("\n".join(line + " " + next(colors) if line.startswith("v ") else line
                             for line in text) + "\n")
    got, res = bake_png(low, str(obj), tmp_path, "vc", 16, 1, maps=("vertex-color",))
    assert res.covered.all() and got.max() == 255


@pytest.mark.parametrize("transform", [{"scale": [1e20, 1e20]}, {"offset": [1e308, -1e308]},
                                       {"scale": [1e300, 1], "offset": [1e300, 0]}])
def test_a_uv_transform_past_the_lookups_range_is_refused(tmp_path, texture, transform):
    """KHR_texture_transform values that are finite but huge put the transformed UV past
    2^63, where the lookup's integer texel index overflows: the texture map held 1e41,
    inf and NaN. They are refused naming the file (exit 2, one line); an MTL's ``-s``
    likewise; a normal map with ``--high-normal-map auto`` is warned of and skipped (the
    bake stays finite)."""
    from test_gltf_reader import glb_bytes
    from test_hostile_images import run_limited

    from bakecli.errors import InputError

    path, _ = texture
    _, doc, data = plane_with_embedded_texture(path)
    doc["extensionsUsed"] = ["KHR_texture_transform"]
    info = {"index": 0, "extensions": {"KHR_texture_transform": transform}}
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {"baseColorTexture": info},
                         "normalTexture": info}]
    glb = tmp_path / "high.glb"
    glb.write_bytes(glb_bytes(doc, data))
    low = write_mesh(unit_quad(), tmp_path / "low.obj")
    out = tmp_path / "out"
    code, _, err, *_ = run_limited("bake", low, glb, "-o", out, "--size", "16",
                                   "--samples", "1", "--maps", "texture")
    assert_clean_failure(_completed(code, err), 2, "high.glb", "UV transform", out=out)
    res = bake(unit_quad(), str(glb), size=16, samples=1, maps=("normal-object",))
    assert np.isfinite(res.maps["normal-object"]).all()
    assert "high_normal_map" not in res.recorded.get("normal-object", {})
    obj = write_mesh(unit_quad(), tmp_path / "high.obj")
    obj.write_text("mtllib high.mtl\nusemtl m\n" + obj.read_text())
    (tmp_path / "high.mtl").write_text(f"newmtl m\nmap_Kd -s 1e30 1 1 {path.name}\n")
    with pytest.raises(InputError, match="UV transform"):
        bake(unit_quad(), str(obj), size=16, samples=1, maps=("texture",))


def test_a_mirrored_layout_is_written_once_and_refused_past_the_memory():
    """`sampled_image` (a mirrored axis doubled) equals the image mirrored by numpy for
    each wrap pair, in one array; a mirrored texture whose doubled layout could not be
    held (a 2^17 x 2^17 image, 206 GB, taken from a broadcast view that costs nothing) is
    refused naming the texture and the mesh, where the same image repeating is not
    checked again (its decode was)."""
    from bakecli.errors import InputError
    from bakecli.hightextures import _check_layout_memory, sampled_image
    from bakecli.mesh.textures import Sampler

    img = np.random.default_rng(2).random((3, 5, 3)).astype(np.float32)
    for wrap in [("repeat", "repeat"), ("mirror", "repeat"), ("clamp", "mirror"),
                 ("mirror", "mirror")]:
        want = img
        if wrap[0] == "mirror":
            want = np.concatenate([want, want[:, ::-1]], axis=1)
        if wrap[1] == "mirror":
            want = np.concatenate([want, want[::-1]], axis=0)
        assert np.array_equal(sampled_image(img, Sampler(wrap)), want), wrap
    huge = np.broadcast_to(np.float32(0.5), (2 ** 17, 2 ** 17, 3))
    _check_layout_memory(huge, Sampler(), "big.png", "high.glb")
    with pytest.raises(InputError, match="big.png.*4 times over") as err:
        _check_layout_memory(huge, Sampler(("mirror", "mirror")), "big.png", "high.glb")
    assert "high.glb" in str(err.value)


def test_a_malformed_texture_entry_spoils_only_its_own_reference(tmp_path, texture):
    """A glTF whose second material names a texture entry that is not an object
    (``"textures": [..., 5]``) still bakes the first material's texture (what --texture
    bakes): the malformed entry once escaped as an AttributeError that dropped every
    material of the file ("the high-poly's materials name none"). Negative indices (a
    texture's, an image's, a WebP source's), which Python read as the last entry, name
    nothing: refused, naming the file."""
    from test_gltf_reader import glb_bytes

    from bakecli.errors import InputError

    path, _ = texture
    _, doc, data = plane_with_embedded_texture(path)
    doc["textures"] = [{"source": 0}, 5]
    doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {"baseColorTexture": {
        "index": 0}}}, {"name": "broken", "pbrMetallicRoughness": {"baseColorTexture": {
            "index": 1}}}]
    glb = tmp_path / "high.glb"
    glb.write_bytes(glb_bytes(doc, data))
    got, _ = bake_png(unit_quad(), str(glb), tmp_path, "glb", 32, 1, maps=("texture",))
    named, _ = bake_png(unit_quad(), str(glb), tmp_path, "named", 32, 1, maps=("texture",),
                        texture=str(path))
    assert np.array_equal(got, named)
    for textures, index in (([{"source": 0}], -1), ([{"source": -1}], 0),
                            ([{"source": 0, "extensions": {"EXT_texture_webp": {
                                "source": -1}}}], 0)):
        doc["textures"] = textures
        doc["materials"] = [{"name": "m", "pbrMetallicRoughness": {"baseColorTexture": {
            "index": index}}}]
        glb.write_bytes(glb_bytes(doc, data))
        with pytest.raises(InputError, match="high.glb.*do not hold it"):
            bake(unit_quad(), str(glb), size=16, samples=1, maps=("texture",))


def test_the_kernels_stand_ins_are_no_textures_own():
    """`shading._NO_TEXTURE_ARRAYS` (written out to keep shading.py free of an import
    cycle) equals `hightextures.NO_TEXTURES.arrays` array for array, dtype, shape and
    values: a drift would compile a second kernel or read a wrong column."""
    from bakecli.hightextures import NO_TEXTURES
    from bakecli.shading import _NO_TEXTURE_ARRAYS

    assert len(_NO_TEXTURE_ARRAYS) == len(NO_TEXTURES.arrays)
    for ours, theirs in zip(_NO_TEXTURE_ARRAYS, NO_TEXTURES.arrays, strict=True):
        assert ours.dtype == theirs.dtype and ours.shape == theirs.shape
        assert np.array_equal(ours, theirs)
