"""The high-poly's data the colour and texture map kinds read, as the mesh files give it.

`MeshArrays.colors` (V, 4) RGBA in [0, 1], `face_material` / `material_names` and
`material_textures`, read from files written here byte by byte, each holding known
values: PLY ``red green blue [alpha]`` (uchar, ushort, float; binary and ASCII, with and
without UVs, whose split reorders the vertices), OBJ ``v x y z r g b`` with ``usemtl``
and an ``mtllib`` naming ``map_Kd`` / ``map_Bump``, glTF COLOR_0 (float, normalized
uchar and ushort; VEC3 and VEC4) with named, unnamed and repeated materials and their
``baseColorTexture`` / ``normalTexture`` (in a GLB's BIN chunk, a data URI, a file
beside it, and a path outside its folder, which is kept as a problem, not read). Each
colour is checked at the vertex's position, so a reordering of vertices that left the
colours behind fails; the fields survive `subset`, `combine` and the winding reversal.
"""

from __future__ import annotations

import base64
import struct

import numpy as np
import pytest
from test_gltf_reader import glb_bytes, gltf_bytes

from bakecli.errors import InputError
from bakecli.mesh import meshio, meshread
from bakecli.mesh.meshio import MeshArrays, combine, load_mesh

# a unit quad of 4 vertices, each with its own colour
QUAD = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float64)
COLORS = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.5],
                   [0.0, 0.0, 1.0, 1.0], [0.2, 0.4, 0.6, 0.8]])


def colour_at(mesh: MeshArrays, point) -> np.ndarray:
    """The colour of the mesh's vertex at `point` (each position one colour)."""
    i = np.flatnonzero(np.abs(mesh.positions - point).sum(axis=1) < 1e-9)
    assert len(i) >= 1
    return mesh.colors[i[0]]


def assert_quad_colours(mesh: MeshArrays, expected: np.ndarray, tol: float) -> None:
    assert mesh.colors is not None and mesh.colors.shape == (len(mesh.positions), 4)
    for p, c in zip(QUAD, expected, strict=True):
        np.testing.assert_allclose(colour_at(mesh, p), c, atol=tol)


# ------------------------------------------------------------------------------ PLY

def ply_quad(kind: str, binary: bool, alpha: bool, uvs: bool) -> bytes:
    """A PLY of the quad with colours of PLY type `kind` ("uchar", "ushort", "float")."""
    scale = {"uchar": 255, "ushort": 65535, "float": 1}[kind]
    code = {"uchar": "u1", "ushort": "<u2", "float": "<f4"}[kind]
    channels = 4 if alpha else 3
    props = "".join(f"property float {a}\n" for a in "xyz")
    if uvs:
        props += "property float s\nproperty float t\n"
    props += "".join(f"property {kind} {c}\n" for c in ("red", "green", "blue", "alpha")
                     [:channels])
    head = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\n"
            f"element vertex 4\n{props}element face 2\n"
            "property list uchar int vertex_indices\nend_header\n").encode()
    values = np.round(COLORS[:, :channels] * scale) if scale > 1 else COLORS[:, :channels]
    rows = []
    for i in range(4):
        cols = [*QUAD[i]] + ([QUAD[i, 0], QUAD[i, 1]] if uvs else [])
        rows.append((cols, values[i]))
    faces = [(0, 1, 2), (0, 2, 3)]
    if not binary:
        body = "".join(" ".join(f"{v:g}" for v in c) + " " + " ".join(
            f"{int(v)}" if scale > 1 else f"{v:.9g}" for v in col) + "\n"
            for c, col in rows)
        body += "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)
        return head + body.encode()
    body = b"".join(np.asarray(c, "<f4").tobytes() + np.asarray(col).astype(code).tobytes()
                    for c, col in rows)
    body += b"".join(struct.pack("<B3i", 3, *f) for f in faces)
    return head + body


@pytest.mark.parametrize("kind", ["uchar", "ushort", "float"])
@pytest.mark.parametrize("binary", [True, False])
@pytest.mark.parametrize("uvs", [False, True])
def test_ply_vertex_colours(tmp_path, kind, binary, uvs):
    path = tmp_path / "q.ply"
    for alpha in (False, True):
        path.write_bytes(ply_quad(kind, binary, alpha, uvs))
        mesh = load_mesh(path)
        expected = COLORS.copy()
        if not alpha:
            expected[:, 3] = 1.0
        tol = {"uchar": 0.5 / 255, "ushort": 0.5 / 65535, "float": 1e-7}[kind]
        assert_quad_colours(mesh, expected, tol)
        assert (mesh.uvs is not None) == uvs
        assert mesh.material_names == [""] and (mesh.face_material == 0).all()


def test_ply_without_colours_has_none(tmp_path):
    path = tmp_path / "q.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                     b"property float y\nproperty float z\nelement face 1\n"
                     b"property list uchar int vertex_indices\nend_header\n"
                     b"0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    assert load_mesh(path).colors is None


# ------------------------------------------------------------------------------ OBJ

def obj_quad(mtllib: str | None, colours: int = 3) -> str:
    """The quad as an OBJ with colours after each vertex (3: rgb, 4: rgba), two
    triangles of materials "red" and "blue"."""
    lines = [f"mtllib {mtllib}"] if mtllib else []
    for p, c in zip(QUAD, COLORS, strict=True):
        lines.append("v " + " ".join(f"{x:g}" for x in p) + " "
                     + " ".join(f"{x:.9g}" for x in c[:colours]))
    lines += [f"vt {p[0]:g} {p[1]:g}" for p in QUAD]
    lines += ["usemtl red", "f 1/1 2/2 3/3", "usemtl blue", "f 1/1 3/3 4/4"]
    return "\n".join(lines) + "\n"


MTL = """newmtl red
Kd 1 0 0
map_Kd red.png
newmtl blue
Kd 0 0 1
map_Kd ../outside.png
map_Bump -bm 0.5 blue_normal.png
"""


@pytest.mark.parametrize("colours", [3, 4])
def test_obj_colours_and_materials(tmp_path, colours):
    (tmp_path / "red.png").write_bytes(b"x")
    (tmp_path / "blue_normal.png").write_bytes(b"x")
    (tmp_path / "q.mtl").write_text(MTL)
    for mtllib in (None, "q.mtl"):
        path = tmp_path / "q.obj"
        path.write_text(obj_quad(mtllib, colours))
        mesh = load_mesh(path)
        expected = COLORS.copy()
        if colours == 3:
            expected[:, 3] = 1.0
        assert_quad_colours(mesh, expected, 1e-9)
        assert sorted(mesh.material_names) == ["blue", "red"]
        # each face's material: the red one holds the vertex at (1, 0, 0)
        red = mesh.material_names.index("red")
        for f, m in zip(mesh.faces, mesh.face_material, strict=True):
            has_x = any(np.allclose(mesh.positions[v], [1, 0, 0]) for v in f)
            assert (m == red) == has_x
        if mtllib is None:
            assert mesh.material_textures == {}
            continue
        red_tex = mesh.material_textures["red"]
        assert red_tex.base_color.path == str((tmp_path / "red.png").resolve())
        assert red_tex.base_color.problem is None and red_tex.normal is None
        blue = mesh.material_textures["blue"]
        assert blue.base_color.path is None and "outside" in blue.base_color.problem
        with pytest.raises(InputError, match="outside the mesh's folder"):
            blue.base_color.require("base colour texture")
        assert blue.normal.path == str((tmp_path / "blue_normal.png").resolve())
        assert blue.normal.scale == 0.5


def test_obj_with_a_material_library_is_read_as_trimesh_reads_it(tmp_path):
    """meshread reads an OBJ whose mtllib exists (parts named after the materials, as
    trimesh names them when the library holds several) to the same arrays."""
    from test_meshread import assert_same_parts

    (tmp_path / "q.mtl").write_text(MTL)
    path = tmp_path / "q.obj"
    path.write_text(obj_quad("q.mtl"))
    assert [p.name for p in meshread.read_obj(path)] == ["blue", "red"]
    assert_same_parts(path)
    (tmp_path / "q.mtl").write_text("newmtl red\nKd 1 0 0\n")  # one material: file names
    assert_same_parts(path)


# ----------------------------------------------------------------------------- glTF

PNG_1x1 = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==")


def gltf_quad(color: str) -> tuple[dict, bytes]:
    """Two primitives of the quad (one triangle each), materials 0 "paint" and 1 (no
    name), COLOR_0 of kind `color`: "float3", "float4", "u8", "u16" (normalized)."""
    pos = QUAD.astype(np.float32).tobytes()
    uvs = np.c_[QUAD[:, 0], 1 - QUAD[:, 1]].astype(np.float32).tobytes()
    if color.startswith("float"):
        n = int(color[-1])
        col, ctype, norm = COLORS[:, :n].astype(np.float32).tobytes(), 5126, False
    else:
        n, top = 4, 255 if color == "u8" else 65535
        dt = np.uint8 if color == "u8" else np.uint16
        col, ctype, norm = np.round(COLORS * top).astype(dt).tobytes(), (
            5121 if color == "u8" else 5123), True
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16).tobytes()
    views, data = [], b""
    for chunk in (pos, uvs, col, idx, PNG_1x1):
        views.append({"buffer": 0, "byteOffset": len(data), "byteLength": len(chunk)})
        data += chunk + b"\0" * (-len(chunk) % 4)
    color_acc = {"bufferView": 2, "componentType": ctype, "count": 4,
                 "type": f"VEC{n}", **({"normalized": True} if norm else {})}
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "quad"}],
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": 0, "TEXCOORD_0": 1, "COLOR_0": 2}, "indices": 4,
             "material": 0},
            {"attributes": {"POSITION": 0, "TEXCOORD_0": 1, "COLOR_0": 2}, "indices": 5,
             "material": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            color_acc,
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"bufferView": 3, "byteOffset": 0, "componentType": 5123, "count": 3,
             "type": "SCALAR"},
            {"bufferView": 3, "byteOffset": 6, "componentType": 5123, "count": 3,
             "type": "SCALAR"}],
        "bufferViews": views,
        "buffers": [{"byteLength": len(data)}],
        "images": [{"bufferView": 4, "mimeType": "image/png"}, {"uri": "normal%20map.png"},
                   {"uri": "../escape.png"},
                   {"uri": "data:image/png;base64," + base64.b64encode(PNG_1x1).decode()}],
        "textures": [{"source": 0}, {"source": 1}, {"source": 2}, {"source": 3}],
        "materials": [
            {"name": "paint", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}},
             "normalTexture": {"index": 1, "scale": 0.75}},
            {"pbrMetallicRoughness": {"baseColorTexture": {"index": 3}},
             "normalTexture": {"index": 2}}],
    }
    return doc, data


@pytest.mark.parametrize("color", ["float3", "float4", "u8", "u16"])
@pytest.mark.parametrize("container", ["glb", "gltf"])
def test_gltf_colours_materials_and_textures(tmp_path, color, container):
    doc, data = gltf_quad(color)
    (tmp_path / "normal map.png").write_bytes(PNG_1x1)
    path = tmp_path / f"q.{container}"
    path.write_bytes(glb_bytes(doc, data) if container == "glb" else gltf_bytes(doc, data))
    mesh = load_mesh(path)
    expected = COLORS.copy()
    if color == "float3":
        expected[:, 3] = 1.0
    tol = {"u8": 0.5 / 255, "u16": 0.5 / 65535}.get(color, 1e-7)
    assert_quad_colours(mesh, expected, tol)
    assert sorted(mesh.material_names) == ["material_1", "paint"]
    assert sorted(mesh.face_material.tolist()) == [0, 1]
    paint = mesh.material_textures["paint"]
    if container == "glb":
        assert paint.base_color.data == PNG_1x1 and paint.base_color.path is None
    else:  # a buffer view of a data-URI buffer: not read
        assert paint.base_color.problem is not None
    assert paint.normal.path == str((tmp_path / "normal map.png").resolve())
    assert paint.normal.scale == 0.75
    other = mesh.material_textures["material_1"]
    assert other.base_color.data == PNG_1x1
    assert other.normal.problem and "outside" in other.normal.problem


def test_gltf_without_materials_keeps_its_colours(tmp_path):
    doc, data = gltf_quad("float4")
    for key in ("images", "textures", "materials"):
        doc.pop(key)
    for prim in doc["meshes"][0]["primitives"]:
        prim.pop("material")
        prim["attributes"].pop("TEXCOORD_0")
    path = tmp_path / "q.glb"
    path.write_bytes(glb_bytes(doc, data))
    mesh = load_mesh(path)
    assert_quad_colours(mesh, COLORS, 1e-7)  # full float precision, not cut to 8 bits
    assert mesh.material_names == [""] and mesh.material_textures == {}


# ------------------------------------------------------------------ kept by the stages

def test_subset_combine_and_reversal_keep_colours_and_materials():
    from dataclasses import replace

    a = MeshArrays(QUAD, [[0, 1, 2], [0, 2, 3]], colors=COLORS, face_material=[1, 0],
                   material_names=["wood", "metal"])
    b = MeshArrays(QUAD + 5, [[0, 1, 2]], face_material=[0], material_names=["metal"])
    both = combine([a, b])
    assert both.material_names == ["wood", "metal"]
    assert both.face_material.tolist() == [1, 0, 1]
    np.testing.assert_array_equal(both.colors[:4], COLORS)
    np.testing.assert_array_equal(both.colors[4:], 1.0)  # no colours: white, opaque
    sub = both.subset(np.array([False, True, True]))
    assert sub.face_material.tolist() == [0, 1] and sub.colors is both.colors
    rev = replace(both, faces=both.faces[:, ::-1])
    assert rev.face_material.tolist() == [1, 0, 1]
    assert combine([b, b]).colors is None


def test_bad_colours_and_materials_are_refused():
    with pytest.raises(InputError, match="NaN or infinite vertex colours at 1"):
        meshio.validate_mesh(MeshArrays(QUAD, [[0, 1, 2]], colors=np.r_[COLORS[:3], [
            [np.nan, 0, 0, 1]]]))
    with pytest.raises(InputError, match="face materials outside"):
        meshio.validate_mesh(MeshArrays(QUAD, [[0, 1, 2]], face_material=[3]))
    with pytest.raises(InputError, match="3 vertex colours for 4"):
        meshio.validate_mesh(MeshArrays(QUAD, [[0, 1, 2]], colors=COLORS[:3]))


def test_texture_paths_stay_in_the_mesh_folder(tmp_path):
    from bakecli.mesh.textures import inside_folder

    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "t.png").write_bytes(b"x")
    (tmp_path / "secret.png").write_bytes(b"x")
    (tmp_path / "a" / "link.png").symlink_to(tmp_path / "secret.png")
    folder = tmp_path / "a"
    assert inside_folder(folder, "t.png")[0] == str((folder / "t.png").resolve())
    for name, why in (("../secret.png", "outside"), (str(tmp_path / "secret.png"),
                                                      "absolute"),
                      ("file:///etc/passwd", "absolute"), ("C:\\x\\t.png", "absolute"),
                      ("link.png", "outside"), ("missing.png", "no such file"),
                      ("", "no file")):
        path, problem = inside_folder(folder, name)
        assert path is None and why in problem, name
