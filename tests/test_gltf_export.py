"""`bake --export-tangents` writes a glb a viewer renders (issue 13, part 5): the low-poly
with its MikkTSpace TANGENT attribute and a material whose normalTexture is the baked
tangent-space map, embedded as PNG. Checked with the Khronos glTF validator (npm
gltf-validator: 0 errors, 0 warnings, 0 infos) and by decoding the embedded texture."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from clitools import run_main
from gltfvalidator import validate

from bakecli.mapfile import read_map
from bakecli.mesh.glb import read_glb

ASSETS = Path(__file__).resolve().parent.parent / "sample_assets"
LOW = ASSETS / "drum_low.obj"
HIGH = ASSETS / "drum_high.ply"
BAKE = ["--size", "64", "--samples", "1", "--export-tangents"]


def _bake(tmp_path: Path, capsys, *extra: str) -> Path:
    out = tmp_path / "out"
    code, _, err = run_main(["bake", LOW, HIGH, "-o", out, *BAKE, *extra], capsys)
    assert code == 0, err
    return out


@pytest.mark.parametrize("extra", [(), ("--format", "png", "--y-down")],
                         ids=["exr", "png-y-down"])
def test_glb_validates_with_its_material(tmp_path, capsys, extra):
    out = _bake(tmp_path, capsys, *extra)
    report = validate(out / "drum_low_tangents.glb")
    issues = report["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    assert issues["numInfos"] == 0, issues["messages"]  # UNUSED_MESH_TANGENT is gone
    codes = {m["code"] for m in issues["messages"]}
    assert "UNUSED_MESH_TANGENT" not in codes and "UNUSED_OBJECT" not in codes, codes
    info = report["info"]
    assert info["materialCount"] == 1 and info["hasTextures"] is True
    images = [r for r in info["resources"] if r["pointer"].startswith("/images/")]
    assert len(images) == 1 and images[0]["mimeType"] == "image/png"
    assert images[0]["image"]["width"] == 64 and images[0]["image"]["height"] == 64


@pytest.mark.parametrize("extra", [(), ("--format", "png", "--y-down")],
                         ids=["exr", "png-y-down"])
def test_embedded_texture_is_the_baked_map_in_gltf_convention(tmp_path, capsys, extra):
    """The texture decodes to the baked tangent map, green up (glTF's convention) even
    for a --y-down bake, within one 16-bit code."""
    out = _bake(tmp_path, capsys, *extra)
    doc, arrays = read_glb(out / "drum_low_tangents.glb")
    prim = doc["meshes"][0]["primitives"][0]
    material = doc["materials"][prim["material"]]
    texture = doc["textures"][material["normalTexture"]["index"]]
    assert doc["images"][texture["source"]]["mimeType"] == "image/png"
    png = tmp_path / "embedded.png"
    png.write_bytes(arrays["images"][texture["source"]].tobytes())
    embedded = read_map(png)
    assert embedded.y_down is False and embedded.encoding == "encoded"
    assert embedded.meta["bakecli:convention"] == "opengl-y-up"
    ext = "png" if "png" in extra else "exr"
    baked = read_map(out / f"drum_low_normal_tangent.{ext}")
    assert baked.y_down == ("--y-down" in extra)
    expected = baked.values * np.float32([1, -1 if baked.y_down else 1, 1])
    assert np.abs(embedded.values - expected).max() <= 2.0 / 65535 + 1e-6
    assert doc["extras"]["bakecli"]["normal_texture"]["convention"] == "opengl-y-up"
    assert json.loads(embedded.meta["bakecli:settings"])["y_down"] is False


def test_without_a_tangent_map_the_glb_has_no_material(tmp_path, capsys):
    out = _bake(tmp_path, capsys, "--maps", "normal-object")
    doc, _ = read_glb(out / "drum_low_tangents.glb")
    assert "materials" not in doc and "material" not in doc["meshes"][0]["primitives"][0]
    report = validate(out / "drum_low_tangents.glb")
    assert report["issues"]["numErrors"] == 0


def test_ao_becomes_the_occlusion_texture(tmp_path, capsys):
    """With ao baked, the material also gets glTF's occlusionTexture: a greyscale PNG
    whose R channel (glTF's occlusion, 1 = open) decodes to the baked ao map within
    half a 16-bit code; the validator reports nothing."""
    out = _bake(tmp_path, capsys, "--maps", "normal-tangent,ao", "--ao-rays", "4")
    report = validate(out / "drum_low_tangents.glb")
    issues = report["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    assert issues["numInfos"] == 0, issues["messages"]
    doc, arrays = read_glb(out / "drum_low_tangents.glb")
    material = doc["materials"][doc["meshes"][0]["primitives"][0]["material"]]
    texture = doc["textures"][material["occlusionTexture"]["index"]]
    png = tmp_path / "occlusion.png"
    png.write_bytes(arrays["images"][texture["source"]].tobytes())
    embedded = read_map(png)
    assert (embedded.kind, embedded.map_name) == ("unit", "ao")
    baked = read_map(out / "drum_low_ao.exr")
    assert np.abs(embedded.values - baked.values).max() <= 0.5 / 65535 + 1e-7
    assert baked.values.min() < 1.0  # the drum's grooves occlude
    assert doc["extras"]["bakecli"]["occlusion_texture"]["map"] == "ao"
