"""High-poly normal-map transfer: the normal baked is the high-poly's mapped normal.

- A flat normal map (a float EXR of (0.5, 0.5, 1): exactly (0, 0, 1)) on the bumpy height
  field bakes the same tangent and object maps as the high-poly without one, within
  1e-4 (the map is decoded in the high's own MikkTSpace frame, whose N is the bake's).
- A plane whose only detail is its normal map, n(x, y) of a height h = A sin(kx) sin(ky)
  (the high plane's UVs are x, y, so its MikkTSpace frame is T = x, B = y, N = z and the
  map's vectors are object normals), baked onto a low plane whose UVs are rotated a
  quarter turn and scaled (so its tangent frame is another): each texel must hold the
  closed-form normal of its point, expressed in the low's frame (T = its +u direction);
  and with --high-normal-map off, flat (0, 0, 1).
- The map reaches the bake from a glTF high-poly's own normalTexture (with its scale)
  and from --high-normal-map; a broken reference is a warning, not a failed bake.
- The fused pass and the staged path agree bit for bit with a normal map applied.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from analytic import grid_mesh, heightfield_pair, unit_quad

from bakecli import bake, tiles
from bakecli.imagefile import write_image
from bakecli.mesh.meshio import MeshArrays

A, K = 0.02, 2 * np.pi * 2


def analytic_normal(x, y):
    """Unit normal of z = A sin(Kx) sin(Ky) at (x, y)."""
    hx = A * K * np.cos(K * x) * np.sin(K * y)
    hy = A * K * np.sin(K * x) * np.cos(K * y)
    n = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def write_normal_map(path, size: int) -> None:
    """The analytic normals as a float EXR (rgb = n * 0.5 + 0.5), texel centres at
    u = (j + 0.5) / size, v = 1 - (i + 0.5) / size (row 0 the top)."""
    c = (np.arange(size) + 0.5) / size
    u, v = np.meshgrid(c, 1 - c)
    write_image(path, (analytic_normal(u, v) * 0.5 + 0.5).astype(np.float32))


def high_plane(n: int = 33) -> MeshArrays:
    """A flat grid over [-0.1, 1.1]^2 at z = 0, normal +z, UVs = (x, y)."""
    x, y, faces = grid_mesh(n, -0.1, 1.1)
    pos = np.stack([x, y, np.zeros_like(x)], 1)
    return MeshArrays(pos, faces, np.tile([0.0, 0.0, 1.0], (len(pos), 1)),
                      np.stack([x, y], 1))


def rotated_low() -> MeshArrays:
    """The unit quad whose UV is (y, 1 - x) * 0.8 + 0.1: a quarter turn and a scale,
    so its +u runs along object +y and +v along object -x."""
    low = unit_quad()
    p = low.positions
    low.uvs = np.stack([p[:, 1], 1 - p[:, 0]], 1) * 0.8 + 0.1
    return low


def test_a_flat_normal_map_bakes_what_the_high_poly_bakes_without_one(tmp_path):
    low, high, _, _ = heightfield_pair(n=201)
    high.uvs = high.positions[:, :2].copy()
    flat = tmp_path / "flat.exr"
    write_image(flat, np.tile(np.float32([0.5, 0.5, 1.0]), (64, 64, 1)))
    common = dict(size=96, samples=4, maps=("normal-tangent", "normal-object"))
    plain = bake(low, high, **common)
    mapped = bake(low, high, high_normal_map=str(flat), **common)
    assert "high_normal_map" in mapped.recorded["normal-tangent"]
    for name in ("normal-tangent", "normal-object"):
        covered = plain.covered
        diff = np.abs(mapped.maps[name] - plain.maps[name])[covered]
        assert diff.max() < 1e-4, (name, diff.max())
        # and the detail is there: the maps are not flat
        assert np.abs(plain.maps[name][covered][:, :2]).max() > 0.1


def expected_low_map(size: int) -> tuple[np.ndarray, np.ndarray]:
    """(tangent-space normals (H, W, 3) of `rotated_low` at texel centres, covered mask):
    the object point of UV (s, t) is x = 1 - (t - 0.1) / 0.8, y = (s - 0.1) / 0.8; the
    low's T = +y, B = cross(N, T) = -x, N = +z."""
    c = (np.arange(size) + 0.5) / size
    s, t = np.meshgrid(c, 1 - c)
    x = 1 - (t - 0.1) / 0.8
    y = (s - 0.1) / 0.8
    n = analytic_normal(x, y)
    expected = np.stack([n[..., 1], -n[..., 0], n[..., 2]], axis=-1)
    inside = (x > 0) & (x < 1) & (y > 0) & (y < 1)
    return expected, inside


def test_a_known_normal_map_bakes_onto_a_low_poly_with_other_uvs(tmp_path):
    nmap = tmp_path / "detail.exr"
    write_normal_map(nmap, 512)
    size = 128
    res = bake(rotated_low(), high_plane(), size=size, samples=1, padding=0,
               maps=("normal-tangent", "normal-object"), high_normal_map=str(nmap))
    expected, inside = expected_low_map(size)
    # texels well inside the low's UV square (their footprint all on it)
    inner = inside & res.covered
    got = res.maps["normal-tangent"][inner]
    want = expected[inner]
    cos = np.clip((got * want).sum(-1) / np.linalg.norm(got, axis=-1), -1, 1)
    angle = np.degrees(np.arccos(cos))
    assert inner.sum() > 0.5 * size * size
    assert angle.mean() < 0.05 and np.percentile(angle, 99) < 0.15, (
        angle.mean(), np.percentile(angle, 99))
    # the detail is real: the unmapped plane bakes flat, far from the closed form
    assert np.degrees(np.arccos(want[:, 2])).max() > 10
    off = bake(rotated_low(), high_plane(), size=size, samples=1, padding=0,
               maps=("normal-tangent",), high_normal_map="off")
    assert np.abs(off.maps["normal-tangent"][inner] - [0, 0, 1]).max() < 1e-6
    # object space: the closed form itself (the high's frame is x, y, z)
    c = (np.arange(size) + 0.5) / size
    s, t = np.meshgrid(c, 1 - c)
    obj = analytic_normal(1 - (t - 0.1) / 0.8, (s - 0.1) / 0.8)
    err = np.degrees(np.arccos(np.clip((res.maps["normal-object"][inner] * obj[inner])
                                       .sum(-1), -1, 1)))
    assert err.mean() < 0.05


def test_a_high_normal_map_in_y_down_is_flipped(tmp_path):
    nmap = tmp_path / "detail.exr"
    write_normal_map(nmap, 256)
    dx = tmp_path / "detail_dx.exr"
    from bakecli.imagefile import read_image

    px = read_image(nmap)[0].copy()
    px[..., 1] = 1 - px[..., 1]  # green down: DirectX
    write_image(dx, px)
    gl = bake(rotated_low(), high_plane(), size=64, samples=1, maps=("normal-object",),
              high_normal_map=str(nmap))
    d3d = bake(rotated_low(), high_plane(), size=64, samples=1, maps=("normal-object",),
               high_normal_map=str(dx), high_normal_y_down=True)
    np.testing.assert_allclose(d3d.maps["normal-object"], gl.maps["normal-object"],
                               atol=1e-5)


def test_the_gltf_normal_texture_is_applied_with_its_scale(tmp_path, caplog):
    """A GLB high plane whose material's normalTexture (scale 0.5) is a PNG beside it:
    the bake applies it, x and y halved; a reference to a missing file warns and bakes
    the geometry."""
    from test_gltf_reader import glb_bytes

    size = 32
    c = (np.arange(size) + 0.5) / size
    u, v = np.meshgrid(c, 1 - c)
    n = analytic_normal(u, v)
    codes = np.rint((n * 0.5 + 0.5) * 65535).astype(np.uint16)
    write_image(tmp_path / "n.png", codes)
    plane = high_plane(9)
    doc, data = _plane_glb(plane, "n.png", 0.5)
    (tmp_path / "high.glb").write_bytes(glb_bytes(doc, data))
    res = bake(unit_quad(), str(tmp_path / "high.glb"), size=size, samples=1, padding=0,
               maps=("normal-object",))
    assert res.recorded["normal-object"]["high_normal_map"] == ["n.png"]
    scaled = n.copy()
    scaled[..., :2] *= 0.5
    scaled /= np.linalg.norm(scaled, axis=-1, keepdims=True)
    inner = res.covered
    err = np.degrees(np.arccos(np.clip((res.maps["normal-object"] * scaled).sum(-1), -1,
                                       1)))[inner]
    assert np.median(err) < 0.05 and err.max() < 1.0, (np.median(err), err.max())
    doc, data = _plane_glb(plane, "missing.png", 1.0)
    (tmp_path / "high2.glb").write_bytes(glb_bytes(doc, data))
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        res = bake(unit_quad(), str(tmp_path / "high2.glb"), size=size, samples=1,
                   maps=("normal-object",))
    assert "missing.png" in caplog.text and "no such file" in caplog.text
    assert np.abs(res.maps["normal-object"][res.covered] - [0, 0, 1]).max() < 1e-6


def _plane_glb(plane: MeshArrays, uri: str, scale: float) -> tuple[dict, bytes]:
    """A glTF document of `plane` (positions, normals, UVs, indices) whose material has
    a normalTexture at `uri` with `scale`."""
    pos = plane.positions.astype(np.float32)
    nrm = plane.normals.astype(np.float32)
    uv = np.c_[plane.uvs[:, 0], 1 - plane.uvs[:, 1]].astype(np.float32)  # glTF v down
    idx = plane.faces.astype(np.uint32).ravel()
    views, data = [], b""
    for chunk in (pos.tobytes(), nrm.tobytes(), uv.tobytes(), idx.tobytes()):
        views.append({"buffer": 0, "byteOffset": len(data), "byteLength": len(chunk)})
        data += chunk + b"\0" * (-len(chunk) % 4)
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "plane"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1,
                                                   "TEXCOORD_0": 2},
                                    "indices": 3, "material": 0}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
             "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
            {"bufferView": 1, "componentType": 5126, "count": len(pos), "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": len(pos), "type": "VEC2"},
            {"bufferView": 3, "componentType": 5125, "count": len(idx), "type": "SCALAR"}],
        "bufferViews": views, "buffers": [{"byteLength": len(data)}],
        "images": [{"uri": uri}], "textures": [{"source": 0}],
        "materials": [{"name": "plane", "normalTexture": {"index": 0, "scale": scale}}],
    }
    return doc, data


@pytest.mark.parametrize("maps", [("normal-tangent", "normal-object"), ("texture",)])
def test_fused_and_staged_agree_with_textures(tmp_path, monkeypatch, maps):
    nmap = tmp_path / "detail.exr"
    write_normal_map(nmap, 128)
    rng = np.random.default_rng(3)
    tex = tmp_path / "t.png"
    write_image(tex, rng.integers(0, 256, (40, 56, 3), dtype=np.uint8))
    low, high, _, _ = heightfield_pair(n=101)
    high.uvs = high.positions[:, :2] * 1.7  # the texture repeats
    kwargs = dict(size=64, samples=4, maps=maps, high_normal_map=str(nmap),
                  texture=str(tex))
    fused = bake(low, high, **kwargs)
    monkeypatch.setattr(tiles, "FUSED_PASS", False)
    staged = bake(low, high, **kwargs)
    for name in maps:
        assert fused.maps[name].tobytes() == staged.maps[name].tobytes(), name


def _with_tangents(doc: dict, data: bytes, tangent) -> bytes:
    """Give the document's one primitive a TANGENT accessor, `tangent` (4,) at every
    vertex; the buffer's bytes with it appended."""
    count = doc["accessors"][0]["count"]
    tan = np.tile(np.float32(tangent), (count, 1))
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(data),
                               "byteLength": tan.nbytes})
    data += tan.tobytes()
    doc["buffers"][0]["byteLength"] = len(data)
    doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1,
                             "componentType": 5126, "count": count, "type": "VEC4"})
    doc["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = len(doc["accessors"]) - 1
    return data


@pytest.mark.parametrize("case", ["mikktspace", "turned", "mirrored node",
                                  "mirrored node, no TANGENT"])
def test_a_gltf_high_poly_decodes_its_normal_map_in_its_own_tangents(tmp_path, case):
    """A GLB high plane with one tilted normal t everywhere in its normalTexture: the
    object normal baked is t in the high's tangent frame. Without TANGENT, MikkTSpace
    of the plane (T = +x, B = +y): t itself. A TANGENT of +y (w = 1) turns the frame (B
    = cross(N, T) = -x): (-t.y, t.x, t.z). A node that mirrors x (scale -1, TANGENT +x):
    T and w follow the mirror (-x, -1), B stays +y: (-t.x, t.y, t.z), which is also
    what MikkTSpace of the mirrored plane gives without TANGENT."""
    from test_gltf_reader import glb_bytes

    t = np.array([0.3, -0.2, 1.0])
    t /= np.linalg.norm(t)
    write_image(tmp_path / "n.png", np.tile(np.rint((t * 0.5 + 0.5) * 65535).astype(
        np.uint16), (16, 16, 1)))
    plane = high_plane(9)
    doc, data = _plane_glb(plane, "n.png", 1.0)
    want = t
    if case == "turned":
        data = _with_tangents(doc, data, (0, 1, 0, 1))
        want = np.array([-t[1], t[0], t[2]])
    elif case.startswith("mirrored"):
        if "no TANGENT" not in case:
            data = _with_tangents(doc, data, (1, 0, 0, 1))
        doc["nodes"][0].update(scale=[-1, 1, 1], translation=[1, 0, 0])
        want = np.array([-t[0], t[1], t[2]])
    (tmp_path / "high.glb").write_bytes(glb_bytes(doc, data))
    res = bake(unit_quad(), str(tmp_path / "high.glb"), size=32, samples=1, padding=0,
               maps=("normal-object",))
    got = res.maps["normal-object"][res.covered]
    assert res.covered.mean() > 0.9
    assert np.abs(got - want).max() < 2e-4, (case, got.mean(0), want)
    convention = res.recorded["normal-object"]["high_normal_map_convention"]
    assert ("glTF TANGENT" in convention) == (case in ("turned", "mirrored node"))


def _two_primitive_glb(tangents, component_type: int = 5126) -> tuple[dict, bytes]:
    """The plane of `_plane_glb` as two primitives (its faces left and right of x = 0.5,
    sharing the vertex accessors), the i-th with a TANGENT of `tangents[i]` at every
    vertex (None: none); int8 normalized ones for component type 5120."""
    plane = high_plane(9)
    doc, data = _plane_glb(plane, "n.png", 1.0)

    def add(arr, kind, ctype, **kw):
        nonlocal data
        doc["bufferViews"].append({"buffer": 0, "byteOffset": len(data),
                                   "byteLength": arr.nbytes})
        data += arr.tobytes() + b"\0" * (-arr.nbytes % 4)
        doc["buffers"][0]["byteLength"] = len(data)
        doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1,
                                 "componentType": ctype, "count": len(arr), "type": kind,
                                 **kw})
        return len(doc["accessors"]) - 1

    attributes = doc["meshes"][0]["primitives"][0]["attributes"]
    cx = plane.positions[plane.faces].mean(1)[:, 0]
    prims = []
    for faces, tangent in zip((plane.faces[cx < 0.5], plane.faces[cx >= 0.5]), tangents,
                              strict=True):
        prim = {"attributes": dict(attributes), "material": 0,
                "indices": add(faces.astype(np.uint32).ravel(), "SCALAR", 5125)}
        if tangent is not None:
            dtype = np.float32 if component_type == 5126 else np.int8
            arr = np.tile(np.asarray(tangent, dtype), (len(plane.positions), 1))
            prim["attributes"]["TANGENT"] = add(
                arr, "VEC4", component_type,
                **({} if component_type == 5126 else {"normalized": True}))
        prims.append(prim)
    doc["meshes"][0]["primitives"] = prims
    return doc, data


@pytest.mark.parametrize("case", ["one primitive without", "both", "both int8",
                                  "non-uniform scale"])
def test_each_primitive_decodes_in_its_own_tangents_or_none_do(tmp_path, case):
    """Two primitives of one mesh, the plane's left and right halves: with TANGENT on
    only one, the parts combine without tangents and both halves decode in MikkTSpace
    (t itself, no half misaligned); with TANGENT on both (the left turned to +y), each
    half decodes in its own (left (-t.y, t.x, t.z), right t); int8 ones (not the core
    spec's float, in a file that does not declare KHR_mesh_quantization, which is
    refused) are not read: MikkTSpace. A node scaling x by 2 with the diagonal TANGENT (1, 1)
    decodes as a renderer does: T = normalize(M T) = (2, 1, 0) / sqrt 5, B = cross(N, T).
    """
    from test_gltf_reader import glb_bytes

    t = np.array([0.3, -0.2, 1.0])
    t /= np.linalg.norm(t)
    write_image(tmp_path / "n.png", np.tile(np.rint((t * 0.5 + 0.5) * 65535).astype(
        np.uint16), (16, 16, 1)))
    turned = np.array([-t[1], t[0], t[2]])
    want_left, want_right, own = turned, t, True
    if case == "one primitive without":
        doc, data = _two_primitive_glb([(0, 1, 0, 1), None])
        want_left, own = t, False
    elif case == "both":
        doc, data = _two_primitive_glb([(0, 1, 0, 1), (1, 0, 0, 1)])
    elif case == "both int8":
        doc, data = _two_primitive_glb([(0, 127, 0, 127), (127, 0, 0, 127)], 5120)
        want_left, own = t, False
    else:
        doc, data = _two_primitive_glb([(1, 1, 0, 1), (1, 1, 0, 1)])
        doc["nodes"][0]["scale"] = [2, 1, 1]
        tangent = np.array([2.0, 1.0, 0.0]) / np.sqrt(5)
        bitangent = np.cross([0, 0, 1.0], tangent)
        want_left = want_right = t[0] * tangent + t[1] * bitangent + t[2] * np.array(
            [0, 0, 1.0])
    (tmp_path / "high.glb").write_bytes(glb_bytes(doc, data))
    size = 32
    res = bake(unit_quad(), str(tmp_path / "high.glb"), size=size, samples=1, padding=0,
               maps=("normal-object",))
    got = res.maps["normal-object"]
    x = np.meshgrid((np.arange(size) + 0.5) / size, np.zeros(size))[0]
    assert res.covered.mean() > 0.9
    for side, want in ((x < 0.45, want_left), (x > 0.55, want_right)):
        np.testing.assert_allclose(got[res.covered & side], np.broadcast_to(
            want, got[res.covered & side].shape), atol=2e-4, err_msg=case)
    convention = res.recorded["normal-object"]["high_normal_map_convention"]
    assert ("glTF TANGENT" in convention) == own


def test_a_zero_gltf_tangent_falls_back_to_mikktspace(tmp_path):
    """A TANGENT whose xyz is zero has no direction: the part decodes in MikkTSpace (t
    itself on the plane, recorded so), as for a NaN one, where the zero tangent once
    dropped the map's x and y (every texel baked the plain normal (0, 0, 1))."""
    from test_gltf_reader import glb_bytes

    t = np.array([0.3, -0.2, 1.0])
    t /= np.linalg.norm(t)
    write_image(tmp_path / "n.png", np.tile(np.rint((t * 0.5 + 0.5) * 65535).astype(
        np.uint16), (16, 16, 1)))
    doc, data = _plane_glb(high_plane(9), "n.png", 1.0)
    data = _with_tangents(doc, data, (0, 0, 0, 1))
    (tmp_path / "high.glb").write_bytes(glb_bytes(doc, data))
    res = bake(unit_quad(), str(tmp_path / "high.glb"), size=16, samples=1, padding=0,
               maps=("normal-object",))
    assert np.abs(res.maps["normal-object"][res.covered] - t).max() < 2e-4
    convention = res.recorded["normal-object"]["high_normal_map_convention"]
    assert "MikkTSpace" in convention and "glTF TANGENT" not in convention


def test_a_normal_map_scale_out_of_range_is_named(tmp_path, caplog):
    """A glTF normalTexture.scale of 1e39 (infinite in float32: every texel would bake the
    unmapped normal) is left out with a warning naming the scale, as any unusable normal
    map is under --high-normal-map auto; a sampler's wrap code written as a float
    (33071.0) is read as the code."""
    from test_gltf_reader import glb_bytes

    from bakecli.mesh.textures import _gltf_sampler

    write_image(tmp_path / "n.png", np.full((4, 4, 3), 128, np.uint8))
    doc, data = _plane_glb(high_plane(9), "n.png", 1e39)
    (tmp_path / "high.glb").write_bytes(glb_bytes(doc, data))
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        res = bake(unit_quad(), str(tmp_path / "high.glb"), size=16, maps=("normal-object",))
    assert "scale 1e+39 goes past" in caplog.text
    assert "high_normal_map" not in res.recorded.get("normal-object", {})
    doc = {"samplers": [{"wrapS": 33071.0, "wrapT": 33648}]}
    assert _gltf_sampler(doc, {"sampler": 0}, (1.0, 0, 0, 0, 1, 0)).wrap == ("clamp", "mirror")
