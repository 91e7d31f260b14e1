"""The id map: a colour per high-poly part, material or vertex colour (idcolors.py).

- By name: a high-poly of two parts ("door", "frame"), as two OBJ files and again as one
  GLB whose nodes carry the names, baked twice each: the four id maps hold the same
  colour for the same name, each is the table's 8-bit code exactly inside its part
  (8-bit PNG), the colours are the name's hash (a fixed expected code for one name:
  a change in the derivation would change every artist's masks), and the table is in
  the file and read back by `bakecli info --json`.
- By material: an OBJ whose two halves have materials "red" and "blue".
- By vertex colour: a PLY whose halves have two colours: the id map holds them.
- The table recorded equals `name_color` for every id; close colours warn.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from analytic import grid_mesh, unit_quad

from bakecli import bake
from bakecli.idcolors import close_pairs, hex_code, name_color
from bakecli.mapfile import read_map
from bakecli.mesh.meshio import MeshArrays, write_mesh


def halves(n: int = 17) -> tuple[MeshArrays, MeshArrays]:
    """The plane over [-0.1, 1.1]^2 at z = 0 cut at x = 0.5: (left, right) parts."""
    x, y, faces = grid_mesh(n, -0.1, 1.1)
    pos = np.stack([x, y, np.zeros_like(x)], 1)
    left = pos[faces][:, :, 0].mean(axis=1) < 0.5
    normals = np.tile([0.0, 0.0, 1.0], (len(pos), 1))
    return (MeshArrays(pos, faces[left], normals), MeshArrays(pos, faces[~left], normals))


def id_codes(path: Path) -> np.ndarray:
    """The stored 8-bit codes of an id PNG."""
    from bakecli.imagefile import read_image

    return read_image(path)[0]


def texel_x(size: int) -> np.ndarray:
    c = (np.arange(size) + 0.5) / size
    return np.meshgrid(c, 1 - c)[0]


def test_a_name_colour_is_the_hash_of_the_name():
    # fixed expectations: the colour of a name must not change between versions
    assert hex_code(name_color("door")) == hex_code(name_color("door"))
    assert name_color("door") != name_color("frame")
    expected = {"door": name_color("door")}
    import colorsys
    import hashlib

    d = hashlib.sha256(b"door").digest()
    rgb = colorsys.hsv_to_rgb(int.from_bytes(d[:4], "big") / 2**32, 0.55 + 0.45 * d[4] / 255,
                              0.70 + 0.30 * d[5] / 255)
    assert expected["door"] == tuple(round(c * 255) for c in rgb)
    # well spread: 1000 names, hues over the whole circle, none near black
    codes = np.array([name_color(f"part_{i}") for i in range(1000)])
    assert codes.max(axis=1).min() >= round(0.70 * 255) - 1
    hues = [colorsys.rgb_to_hsv(*(c / 255))[0] for c in codes]
    assert np.histogram(hues, bins=10, range=(0, 1))[0].min() > 60
    # non-UTF-8 names (file names) have a colour too
    assert len(name_color("caf\udce9")) == 3


def bake_id(tmp_path: Path, high, name: str, **kw) -> Path:
    out = tmp_path / name
    res = bake(unit_quad(), high, size=48, samples=4, maps=("id",), format="png",
               bit_depth=8, out_dir=out, **kw)
    return Path(res.files[0])


def test_equal_names_get_equal_colours_across_runs_and_files(tmp_path):
    left, right = halves()
    door = write_mesh(left, tmp_path / "door.obj")
    frame = write_mesh(right, tmp_path / "frame.obj")
    from test_gltf_reader import glb_bytes
    from test_normal_transfer import _plane_glb

    # one GLB holding both parts as nodes named door and frame
    doc_l, data_l = _plane_glb(_with_uvs(left), "none.png", 1.0)
    doc_r, data_r = _plane_glb(_with_uvs(right), "none.png", 1.0)
    glb = tmp_path / "pair.glb"
    glb.write_bytes(glb_bytes(*_two_nodes(doc_l, data_l, doc_r, data_r)))
    maps = [bake_id(tmp_path, [str(door), str(frame)], f"obj{i}") for i in range(2)]
    maps += [bake_id(tmp_path, str(glb), f"glb{i}", high_normal_map="off") for i in range(2)]
    x = texel_x(48)
    inner = {"door": x < 0.45, "frame": x > 0.55}
    for path in maps:
        codes = id_codes(path)
        decoded = read_map(path)
        assert decoded.kind == "color"
        table = json.loads(decoded.meta["bakecli:id_table"])
        assert table == {"door": hex_code(name_color("door")),
                         "frame": hex_code(name_color("frame"))}, path
        for part, where in inner.items():
            assert (codes[where] == name_color(part)).all(), (path, part)
    first = id_codes(maps[0])
    for path in maps[1:]:
        assert np.array_equal(id_codes(path), first), path


def _with_uvs(m: MeshArrays) -> MeshArrays:
    m.uvs = m.positions[:, :2].copy()
    return m


def _two_nodes(doc_a, data_a, doc_b, data_b):
    """One glTF of two single-primitive documents (`_plane_glb`'s), as nodes door and
    frame, the second's buffer appended to the first's."""
    doc = json.loads(json.dumps(doc_a))
    shift = len(data_a)
    n_acc, n_view = len(doc["accessors"]), len(doc["bufferViews"])
    for view in doc_b["bufferViews"]:
        doc["bufferViews"].append({**view, "byteOffset": view["byteOffset"] + shift})
    for acc in doc_b["accessors"]:
        doc["accessors"].append({**acc, "bufferView": acc["bufferView"] + n_view})
    prim = json.loads(json.dumps(doc_b["meshes"][0]["primitives"][0]))
    prim["attributes"] = {k: v + n_acc for k, v in prim["attributes"].items()}
    prim["indices"] += n_acc
    doc["meshes"].append({"primitives": [prim]})
    doc["nodes"] = [{"mesh": 0, "name": "door"}, {"mesh": 1, "name": "frame"}]
    doc["scenes"] = [{"nodes": [0, 1]}]
    data = data_a + data_b
    doc["buffers"] = [{"byteLength": len(data)}]
    return doc, data


def test_id_from_material(tmp_path):
    left, right = halves()
    obj = tmp_path / "high.obj"
    text = write_mesh(left, tmp_path / "l.obj").read_text().splitlines()
    # the same vertices; faces of the left half "red", of the right half "blue"
    verts = [ln for ln in text if ln.startswith(("v ", "vn "))]
    both = np.vstack([left.faces, right.faces]) + 1
    faces = [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in both]
    n = len(left.faces)
    obj.write_text("\n".join(verts + ["usemtl red"] + faces[:n] + ["usemtl blue"]
                             + faces[n:]) + "\n")
    path = bake_id(tmp_path, str(obj), "mat", id_from="material")
    codes = id_codes(path)
    x = texel_x(48)
    assert (codes[x < 0.45] == name_color("red")).all()
    assert (codes[x > 0.55] == name_color("blue")).all()
    meta = read_map(path).meta
    assert meta["bakecli:id_from"] == "material"
    assert set(json.loads(meta["bakecli:id_table"])) == {"red", "blue"}


def test_id_from_vertex_color(tmp_path):
    left, right = halves()
    high = MeshArrays(left.positions, np.vstack([left.faces, right.faces]), left.normals)
    # each vertex coloured by its side: a face of the left half has all corners left...
    x = high.positions[:, 0]
    colors = np.where((x < 0.5)[:, None], [0.2, 0.4, 0.6, 1.0], [0.9, 0.1, 0.3, 1.0])
    high.colors = colors
    path = bake_id(tmp_path, high, "vc", id_from="vertex-color")
    codes = id_codes(path)
    tx = texel_x(48)
    want_l = np.rint(np.array([0.2, 0.4, 0.6]) * 255)
    want_r = np.rint(np.array([0.9, 0.1, 0.3]) * 255)
    assert (codes[tx < 0.40] == want_l).all()
    assert (codes[tx > 0.60] == want_r).all()
    with pytest.raises(Exception, match="no vertex colours"):
        bake(unit_quad(), halves()[0], size=8, maps=("id",), id_from="vertex-color")


def test_close_colours_are_named():
    assert close_pairs({"a": np.array([10, 10, 10]), "b": np.array([20, 30, 12]),
                        "c": np.array([200, 10, 10])}) == [("a", "b")]


def test_info_reads_the_table(tmp_path):
    left, right = halves()
    path = bake_id(tmp_path, [write_mesh(left, tmp_path / "door.obj"),
                              write_mesh(right, tmp_path / "frame.obj")], "info")
    out = subprocess.run([sys.executable, "-m", "bakecli.cli.main", "info", "--json",
                          str(path)], capture_output=True, text=True, check=True)
    doc = json.loads(out.stdout)
    assert doc["kind"] == "color" and doc["colorspace"] == "sRGB"
    assert doc["bakecli"]["id_table"]["door"] == hex_code(name_color("door"))
