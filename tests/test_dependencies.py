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
from bakecli.mesh.meshio import write_mesh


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
    want = {str((tmp_path / n).resolve()) for n in ("high.mtl", "albedo.png", "normal.png")}
    assert set(side_files(obj)) == want  # gone.png is missing: nothing to watch
    assert side_files(obj, materials=False) == []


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
    assert side_files(gltf) == sorted(str((tmp_path / n).resolve())
                                      for n in ("geo.bin", "my tex.png"))
    assert side_files(gltf, materials=False) == [str((tmp_path / "geo.bin").resolve())]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    glb = tmp_path / "a.glb"
    glb.write_bytes(b"glTF" + (2).to_bytes(4, "little") + (20 + len(text)).to_bytes(4, "little")
                    + len(text).to_bytes(4, "little") + b"JSON" + text)
    assert side_files(glb) == side_files(gltf)
    (tmp_path / "bad.gltf").write_text("{not json")
    assert side_files(tmp_path / "bad.gltf") == []  # the load words what is wrong


def test_a_usd_file_brings_the_layers_it_composes(tmp_path):
    pytest.importorskip("pxr")
    (tmp_path / "geo.usda").write_text(
        '#usda 1.0\ndef Mesh "m"\n{\n    int[] faceVertexCounts = [3]\n'
        '    int[] faceVertexIndices = [0, 1, 2]\n'
        '    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]\n}\n')
    (tmp_path / "look.usda").write_text('#usda 1.0\n(\n    subLayers = [@./geo.usda@]\n)\n')
    (tmp_path / "root.usda").write_text('#usda 1.0\n(\n    subLayers = [@./look.usda@]\n)\n')
    assert side_files(tmp_path / "root.usda") == sorted(
        str((tmp_path / n).resolve()) for n in ("geo.usda", "look.usda"))
    assert side_files(tmp_path / "geo.usda") == []


def test_formats_without_side_files_bring_nothing(tmp_path):
    low, _, _, _ = heightfield_pair(n=5)
    for ext in ("ply", "stl", "off"):
        write_mesh(low, tmp_path / f"m.{ext}")
        assert side_files(tmp_path / f"m.{ext}") == []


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
