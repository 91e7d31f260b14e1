"""--depfile lists every file a bake reads (mesh/dependencies.py, outnames.bake_inputs):
an OBJ's material library and its textures, a glTF's buffers and images, a USD file's
layers, the option textures; a low-poly's materials are left out (they change no map),
and so is what is missing or outside the mesh's folder. Then make rebakes when one of
them changes."""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path

import numpy as np
import pytest
from analytic import heightfield_pair
from clitools import run_main

from bakecli.imagefile import write_image
from bakecli.mesh.dependencies import side_files
from bakecli.mesh.meshio import load_mesh, write_mesh


def _obj_with_material(folder: Path, name: str = "high") -> Path:
    """An OBJ whose library names a colour texture, a normal map and a missing file."""
    _, high, _, _ = heightfield_pair(n=11)
    p = high.positions
    high.uvs = (p[:, :2] - p[:, :2].min(0)) / np.ptp(p[:, :2], axis=0)
    obj = folder / f"{name}.obj"
    write_mesh(high, obj)
    body = obj.read_text()
    obj.write_text(f"mtllib {name}.mtl\nusemtl m\n" + body)
    (folder / f"{name}.mtl").write_text(
        "newmtl m\nmap_Kd albedo.png\nnorm normal.png\nnewmtl other\nmap_Kd gone.png\n")
    write_image(folder / "albedo.png", np.full((4, 4, 3), 128, np.uint8))
    write_image(folder / "normal.png", np.tile(np.uint8([128, 128, 255]), (4, 4, 1)))
    return obj


def test_an_obj_brings_its_library_and_the_textures_it_names(tmp_path):
    obj = _obj_with_material(tmp_path)
    want = {str((tmp_path / n).resolve()): "material"
            for n in ("high.mtl", "albedo.png", "normal.png")}
    assert side_files(obj) == want  # gone.png is missing: nothing to watch
    assert load_mesh(obj).sources == want


def test_a_gltf_brings_its_buffers_and_images_but_not_data_uris(tmp_path):
    (tmp_path / "geo.bin").write_bytes(bytes(12))
    write_image(tmp_path / "my tex.png", np.zeros((2, 2, 3), np.uint8))
    doc = {"asset": {"version": "2.0"},
           "buffers": [{"uri": "geo.bin", "byteLength": 12},
                       {"uri": "data:application/octet-stream;base64,"
                               + base64.b64encode(bytes(4)).decode(), "byteLength": 4}],
           "images": [{"uri": "my%20tex.png"}, {"uri": "../outside.png"},
                      {"uri": "missing.png"}]}
    gltf = tmp_path / "a.gltf"
    gltf.write_text(json.dumps(doc))
    want = {str((tmp_path / "geo.bin").resolve()): "geometry",
            str((tmp_path / "my tex.png").resolve()): "material"}
    assert side_files(gltf) == want
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    glb = tmp_path / "a.glb"
    glb.write_bytes(b"glTF" + (2).to_bytes(4, "little") + (20 + len(text)).to_bytes(4, "little")
                    + len(text).to_bytes(4, "little") + b"JSON" + text)
    assert side_files(glb) == want
    bom = tmp_path / "bom.gltf"
    bom.write_bytes(b"\xef\xbb\xbf" + json.dumps(doc).encode())  # read as the loader reads
    assert side_files(bom) == want


@pytest.mark.parametrize("text", ["{not json", '{"images": 5, "buffers": {"uri": 3}}',
                                  '{"images": [5, {"uri": 7}, {"uri": ""}]}', "[1, 2]",
                                  "[" * 100_000 + "]" * 100_000])
def test_a_malformed_gltf_brings_nothing_and_raises_nothing(tmp_path, text):
    """Listing never fails: what the loader refuses it words itself (exit 2)."""
    (tmp_path / "bad.gltf").write_text(text)
    assert side_files(tmp_path / "bad.gltf") == {}


def test_a_usd_file_brings_the_layers_it_composes(tmp_path):
    pytest.importorskip("pxr")
    (tmp_path / "geo.usda").write_text(
        '#usda 1.0\ndef Mesh "m"\n{\n    int[] faceVertexCounts = [3]\n'
        '    int[] faceVertexIndices = [0, 1, 2]\n'
        '    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]\n}\n')
    (tmp_path / "look.usda").write_text('#usda 1.0\n(\n    subLayers = [@./geo.usda@]\n)\n')
    (tmp_path / "root.usda").write_text('#usda 1.0\n(\n    subLayers = [@./look.usda@]\n)\n')
    assert side_files(tmp_path / "root.usda") == {
        str((tmp_path / n).resolve()): "geometry" for n in ("geo.usda", "look.usda")}
    assert side_files(tmp_path / "geo.usda") == {}
    (tmp_path / "broken.usda").write_text("#usda 1.0\ndef Mesh { oops")
    (tmp_path / "top.usda").write_text('#usda 1.0\n(\n    subLayers = [@./broken.usda@]\n)\n')
    assert side_files(tmp_path / "top.usda") == {}  # or its layers: never an exception


def test_formats_without_side_files_bring_nothing(tmp_path):
    low, _, _, _ = heightfield_pair(n=5)
    for ext in ("ply", "stl", "off"):
        write_mesh(low, tmp_path / f"m.{ext}")
        assert side_files(tmp_path / f"m.{ext}") == {}


def test_the_depfile_lists_what_the_bake_reads(tmp_path, capsys):
    """The high's library and textures, the --texture file, the low's own library left
    out; result.inputs is the same list."""
    high = _obj_with_material(tmp_path)
    low = _obj_with_material(tmp_path, "low")  # its library and textures: not listed
    os.remove(tmp_path / "low.mtl")
    (tmp_path / "low.mtl").write_text("newmtl m\nmap_Kd low_only.png\n")
    write_image(tmp_path / "low_only.png", np.zeros((2, 2, 3), np.uint8))
    write_image(tmp_path / "extra.png", np.zeros((2, 2, 3), np.uint8))
    dep = tmp_path / "bake.d"
    code, _, err = run_main(["bake", low, high, "-o", tmp_path / "out", "--size", "16",
                             "--samples", "1", "--maps", "normal-tangent,texture",
                             "--texture", tmp_path / "extra.png", "--depfile", dep], capsys)
    assert code == 0, err
    rule = dep.read_text().splitlines()[0]
    prerequisites = rule.split(": ", 1)[1].split(" ")
    assert prerequisites[:2] == [str(low), str(high)]
    resolved = {str(Path(p).resolve()) for p in prerequisites}
    for name in ("high.mtl", "albedo.png", "normal.png", "extra.png"):
        assert str((tmp_path / name).resolve()) in resolved, name
    assert str((tmp_path / "low.mtl").resolve()) not in resolved
    assert str((tmp_path / "low_only.png").resolve()) not in resolved


def test_every_high_poly_of_a_list_and_its_files_are_inputs(tmp_path):
    """A bake of two high-poly files lists both and both's libraries and textures; an
    output that would overwrite the second one's texture is refused before the bake."""
    from bakecli import bake
    from bakecli.errors import InputError

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    one = _obj_with_material(tmp_path / "a", "one")
    two = _obj_with_material(tmp_path / "b", "two")
    low, _, _, _ = heightfield_pair(n=5)
    write_mesh(low, tmp_path / "x.obj")
    result = bake(str(tmp_path / "x.obj"), [str(one), str(two)], size=16, samples=1,
                  maps=("normal-tangent",))
    assert result.inputs[:3] == [str(tmp_path / "x.obj"), str(one), str(two)]
    resolved = {str(Path(p).resolve()) for p in result.inputs}
    for f in ("a/one.mtl", "b/two.mtl", "b/albedo.png", "b/normal.png"):
        assert str((tmp_path / f).resolve()) in resolved, f
    # the second high's library names the file the bake would write into b/
    write_image(tmp_path / "b" / "x_normal_tangent.exr", np.zeros((2, 2, 3), np.float32))
    (tmp_path / "b" / "two.mtl").write_text("newmtl m\nmap_Kd x_normal_tangent.exr\n")
    before = (tmp_path / "b" / "x_normal_tangent.exr").read_bytes()
    with pytest.raises(InputError, match="overwrite this input"):
        bake(str(tmp_path / "x.obj"), [str(one), str(two)], size=16, samples=1,
             maps=("normal-tangent",), out_dir=tmp_path / "b")
    assert (tmp_path / "b" / "x_normal_tangent.exr").read_bytes() == before


def test_a_depfile_over_a_file_the_mesh_brought_is_refused(tmp_path, capsys):
    """--depfile naming the high-poly's material library: exit 2, the library kept."""
    high = _obj_with_material(tmp_path)
    low, _, _, _ = heightfield_pair(n=5)
    write_mesh(low, tmp_path / "low.obj")
    mtl = tmp_path / "high.mtl"
    before = mtl.read_bytes()
    code, _, err = run_main(["bake", tmp_path / "low.obj", high, "-o", tmp_path / "out",
                             "--size", "16", "--samples", "1", "--maps", "normal-tangent",
                             "--depfile", mtl], capsys)
    assert code == 2 and "--depfile would overwrite this input" in err, err
    assert len(err.strip().splitlines()) == 1
    assert mtl.read_bytes() == before
