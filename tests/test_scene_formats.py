"""FBX and USD in (bakecli/mesh/fbx.py, usd.py), without Blender: files Blender wrote
(tests/data/scenes/, see its README) against the OBJ/PLY/glb they were made from, and
hand-written USD for what Blender does not write (axes, units, transforms, UV sets,
winding, subsets, what is warned about).

The round trips bake the same pair from the original and from Blender's FBX and USD and
compare the maps over the covered texels (they must cover the same texels): tangent and
object-space normals within 0.01 degrees on average (measured: 0.0001 to 0.0011).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bakecli
from bakecli import BakeSettings
from bakecli.errors import InputError
from bakecli.mesh import polygons
from bakecli.mesh.meshio import load_mesh
from bakecli.mesh.usd import read_usd

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "tests" / "data" / "scenes"
ASSETS = ROOT / "sample_assets"
SETTINGS = BakeSettings(size=(128, 128), samples=4, maps=("normal-tangent", "normal-object"))


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _same_maps(reference, other) -> dict:
    assert np.array_equal(reference.covered, other.covered)
    means = {}
    for name in SETTINGS.maps:
        a = _angles(reference.maps[name][reference.covered], other.maps[name][other.covered])
        means[name] = float(a.mean())
        assert a.mean() < 0.01, (name, a.mean(), a.max())
    return means


@pytest.mark.parametrize("kind", ["fbx", "usdc"])
def test_drum_baked_from_blenders_export_equals_the_original(kind):
    """The drum's low-poly as FBX and as USD, its high-poly as FBX (Blender's USD of the
    high-poly is not vendored: 1 MB; make test-blender bakes it)."""
    reference = bakecli.bake(ASSETS / "drum_low.obj", [ASSETS / "drum_high.ply"], SETTINGS)
    other = bakecli.bake(SCENES / f"drum_low.{kind}", [SCENES / "drum_high.fbx"], SETTINGS)
    _same_maps(reference, other)


@pytest.mark.parametrize("kind", ["fbx", "usdc"])
def test_multi_part_asset_groups_and_maps_equal_the_glb(kind):
    """Two _low/_high parts with rotated, scaled object transforms: the parts are named
    after the objects (so the bake groups pair), in world space, and bake as the glb."""
    reference = bakecli.bake(SCENES / "multi_low.glb", [SCENES / "multi_high.glb"], SETTINGS)
    low = load_mesh(SCENES / f"multi_low.{kind}")
    assert sorted(low.part_names) == ["door_low", "knob_low"]
    assert sorted(load_mesh(SCENES / f"multi_high.{kind}").part_names) == ["door_high",
                                                                          "knob_high"]
    other = bakecli.bake(SCENES / f"multi_low.{kind}", [SCENES / f"multi_high.{kind}"],
                         SETTINGS)
    _same_maps(reference, other)


@pytest.mark.parametrize("name", ["crate_low.fbx", "crate_low.usda", "crate_low.usdc",
                                  "drum_low.fbx", "drum_low.usdc"])
def test_lows_equal_the_obj_corner_by_corner(name):
    """The same triangles in the same order, their corners' positions, UVs and normals
    (Blender holds them as float32: within its rounding), each OBJ vertex once."""
    obj = load_mesh(ASSETS / (name.split(".")[0] + ".obj"))
    scene = load_mesh(SCENES / name)
    assert scene.faces.shape == obj.faces.shape
    np.testing.assert_allclose(scene.positions[scene.faces], obj.positions[obj.faces],
                               atol=2e-6)
    np.testing.assert_allclose(scene.uvs[scene.faces], obj.uvs[obj.faces], atol=1e-6)
    np.testing.assert_allclose(scene.normals[scene.faces], obj.normals[obj.faces], atol=1e-4)
    assert len(scene.positions) == len(obj.positions)


# ------------------------------------------------------------------ hand-written FBX

ASCII_FBX = """; FBX 7.4.0 project file
FBXHeaderExtension:  {{
	FBXHeaderVersion: 1003
	FBXVersion: 7400
}}
GlobalSettings:  {{
	Version: 1000
	Properties70:  {{
		P: "UpAxis", "int", "Integer", "",{up}
		P: "UpAxisSign", "int", "Integer", "",1
		P: "FrontAxis", "int", "Integer", "",{front}
		P: "FrontAxisSign", "int", "Integer", "",{front_sign}
		P: "CoordAxis", "int", "Integer", "",0
		P: "CoordAxisSign", "int", "Integer", "",1
		P: "UnitScaleFactor", "double", "Number", "",{unit}
	}}
}}
Objects:  {{
	Geometry: 100, "Geometry::quad", "Mesh" {{
		Vertices: *12 {{
			a: 0,0,0,1,0,0,1,1,0,0,1,0
		}}
		PolygonVertexIndex: *4 {{
			a: 0,1,2,-4
		}}
		LayerElementUV: 0 {{
			Name: "UVMap"
			MappingInformationType: "ByPolygonVertex"
			ReferenceInformationType: "IndexToDirect"
			UV: *8 {{
				a: 0,0,1,0,1,1,0,1
			}}
			UVIndex: *4 {{
				a: 0,1,2,3
			}}
		}}
		LayerElementUV: 1 {{
			Name: "Lightmap"
			MappingInformationType: "ByPolygonVertex"
			ReferenceInformationType: "IndexToDirect"
			UV: *8 {{
				a: 0.5,0.5,0.6,0.5,0.6,0.6,0.5,0.6
			}}
			UVIndex: *4 {{
				a: 0,1,2,3
			}}
		}}
		Layer: 0 {{
			LayerElement:  {{
				Type: "LayerElementUV"
				TypedIndex: 0
			}}
		}}
		Layer: 1 {{
			LayerElement:  {{
				Type: "LayerElementUV"
				TypedIndex: 1
			}}
		}}
	}}
	Model: 200, "Model::plate_low", "Mesh" {{
		Properties70:  {{
			P: "Lcl Translation", "Lcl Translation", "", "A",10,20,30
			P: "Lcl Scaling", "Lcl Scaling", "", "A",2,2,2
		}}
	}}
}}
Connections:  {{
	C: "OO",100,200
	C: "OO",200,0
}}
"""


def test_ascii_fbx_units_axes_transform_and_uv_sets(tmp_path):
    """ASCII FBX (which Blender cannot write): a Y-up file in centimetres (UnitScaleFactor
    1) reads in metres after its node's translation and scale; a Z-up file (UpAxis 2,
    FrontAxis -1) is turned to Y up; the quad is one fan; the second UV layer by name."""
    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    world = (quad * 2 + [10, 20, 30]) * 0.01
    path = tmp_path / "plate.fbx"
    path.write_text(ASCII_FBX.format(up=1, front=2, front_sign=1, unit=1))
    mesh = load_mesh(path)
    assert mesh.part_names == ["plate_low"]
    np.testing.assert_allclose(mesh.positions[mesh.faces], world[[[0, 1, 2], [0, 2, 3]]],
                               atol=1e-12)
    np.testing.assert_allclose(mesh.uvs[mesh.faces[0]], [[0, 0], [1, 0], [1, 1]])
    lightmap = load_mesh(path, uv_set="Lightmap")
    np.testing.assert_allclose(lightmap.uvs.max(axis=0), [0.6, 0.6])
    with pytest.raises(InputError, match="no UV set 'st'.*'UVMap', 'Lightmap'"):
        load_mesh(path, uv_set="st")
    path.write_text(ASCII_FBX.format(up=2, front=1, front_sign=-1, unit=100))
    z_up = load_mesh(path)
    expected = (quad * 2 + [10, 20, 30])[:, [0, 2, 1]] * [1, 1, -1]
    np.testing.assert_allclose(z_up.positions[z_up.faces], expected[[[0, 1, 2], [0, 2, 3]]],
                               atol=1e-9)


def test_uv_set_through_the_command(tmp_path, capsys):
    from clitools import run_main

    path = tmp_path / "plate_low.fbx"
    path.write_text(ASCII_FBX.format(up=1, front=2, front_sign=1, unit=100))
    high = ASSETS / "crate_high.ply"
    code, _, err = run_main(["bake", path, high, "-o", tmp_path / "out", "--size", "32",
                             "--maps", "height", "--uv-set", "Lightmap", "--json"], capsys)
    assert code in (0, 1), err  # the plate is far from the crate: misses are exit 1
    code, _, err = run_main(["bake", path, high, "-o", tmp_path / "out2", "--size", "32",
                             "--uv-set", "nope"], capsys)
    assert code == 2 and "no UV set 'nope'" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ hand-written USD

def _usda(tmp_path: Path, body: str, name: str = "scene.usda", up: str = "Y",
          meters: float = 1.0, extra: str = "") -> Path:
    path = tmp_path / name
    path.write_text(f'#usda 1.0\n(\n    upAxis = "{up}"\n    metersPerUnit = {meters}\n'
                    f"{extra})\n{body}\n")
    return path


QUAD = """
def Xform "thing_low" {{
    double3 xformOp:translate = (1, 2, 3)
    float3 xformOp:scale = (2, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:scale"]
    def Mesh "mesh" {{
        point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        uniform token orientation = "{orientation}"
        uniform token subdivisionScheme = "none"
        texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (
            interpolation = "vertex")
        texCoord2f[] primvars:lightmap = [(0.5, 0.5), (0.6, 0.5), (0.6, 0.6), (0.5, 0.6)] (
            interpolation = "faceVarying")
        normal3f[] normals = [(0, 0, 1)] (interpolation = "constant")
    }}
}}
"""


def test_usd_axes_units_transforms_and_fans(tmp_path):
    """A Z-up stage in centimetres: points scaled by metersPerUnit after the Xform
    (translate, scale), then turned to Y up ((x, y, z) -> (x, z, -y)); the quad is one
    fan (0, 1, 2), (0, 2, 3); the constant normal +Z becomes +Y."""
    path = _usda(tmp_path, QUAD.format(orientation="rightHanded"), up="Z", meters=0.01)
    mesh = load_mesh(path)
    assert mesh.part_names == ["thing_low"]
    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    world = (quad * 2 + [1, 2, 3]) * 0.01
    expected = world[:, [0, 2, 1]] * [1, 1, -1]
    np.testing.assert_allclose(mesh.positions[mesh.faces],
                               expected[[[0, 1, 2], [0, 2, 3]]], atol=1e-12)
    np.testing.assert_allclose(mesh.normals, np.tile([0.0, 1.0, 0.0], (4, 1)), atol=1e-12)
    np.testing.assert_allclose(mesh.uvs[mesh.faces[0]], [[0, 0], [1, 0], [1, 1]])


def test_usd_left_handed_mesh_is_rewound(tmp_path):
    right = load_mesh(_usda(tmp_path, QUAD.format(orientation="rightHanded"), "r.usda"))
    left = load_mesh(_usda(tmp_path, QUAD.format(orientation="leftHanded"), "l.usda"))
    np.testing.assert_array_equal(left.positions[left.faces],
                                  right.positions[right.faces][:, [0, 2, 1]])


def test_usd_uv_sets(tmp_path):
    path = _usda(tmp_path, QUAD.format(orientation="rightHanded"))
    assert np.allclose(load_mesh(path).uvs.max(axis=0), [1, 1])  # st, the default
    lightmap = load_mesh(path, uv_set="lightmap")
    assert np.allclose(lightmap.uvs.max(axis=0), [0.6, 0.6])
    with pytest.raises(InputError, match="no UV set 'nope'.*'lightmap', 'st'"):
        load_mesh(path, uv_set="nope")
    with pytest.raises(InputError, match="FBX and USD files only"):
        load_mesh(ASSETS / "crate_low.obj", uv_set="st")


def test_usd_ignored_features_are_warned_about(tmp_path, caplog):
    body = QUAD.format(orientation="rightHanded").replace('"none"', '"catmullClark"')
    body += '\ndef SkelRoot "rig" {\n}\ndef BasisCurves "hair" {\n}\n'
    path = _usda(tmp_path, body, extra="    startTimeCode = 1\n    endTimeCode = 24\n")
    with caplog.at_level("WARNING", logger="bakecli"):
        load_mesh(path, role="high-poly")
    text = caplog.text
    for needle in ("animation", "skinning", "subdivision surface", "curve"):
        assert needle in text, (needle, text)


def test_usd_material_subsets(tmp_path):
    body = """
def Mesh "two" {
    point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0)]
    int[] faceVertexCounts = [3, 3, 3]
    int[] faceVertexIndices = [0, 1, 2, 0, 2, 3, 1, 4, 2]
    def GeomSubset "red" {
        uniform token elementType = "face"
        uniform token familyName = "materialBind"
        int[] indices = [2]
        rel material:binding = </Looks/red>
    }
}
def Scope "Looks" {
    def Material "red" {
    }
}
"""
    parts = read_usd(_usda(tmp_path, body))
    assert parts[0].material_names == ["", "red"]
    assert parts[0].face_material.tolist() == [0, 0, 1]


def test_usdz_package(tmp_path):
    """A usdz (usd-core's own packager, of Blender's crate USDA) reads as the USDA."""
    import shutil

    from pxr import UsdUtils

    shutil.copy(SCENES / "crate_low.usda", tmp_path / "crate_low.usda")
    assert UsdUtils.CreateNewUsdzPackage(str(tmp_path / "crate_low.usda"),
                                         str(tmp_path / "crate_low.usdz"))
    packed, plain = load_mesh(tmp_path / "crate_low.usdz"), load_mesh(SCENES / "crate_low.usda")
    for what in ("positions", "faces", "normals", "uvs"):
        np.testing.assert_array_equal(getattr(packed, what), getattr(plain, what))


# ------------------------------------------------------------------ the shared parts

def test_fans_and_welding():
    tri, polygon = polygons.fan_triangles(np.array([3, 4, 2, 5]))
    assert tri.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [9, 10, 11], [9, 11, 12],
                            [9, 12, 13]]
    assert polygon.tolist() == [0, 1, 1, 3, 3, 3]
    rng = np.random.default_rng(3)
    rows = rng.integers(0, 4, (500, 3)).astype(float)
    rows[::7, 0] = -0.0  # -0 and 0 are one value
    vertex, first = polygons.weld([rows])
    keys = [tuple(r) for r in np.where(rows == 0, 0.0, rows)]
    order = list(dict.fromkeys(keys))  # distinct rows in order of first use
    assert [order[v] for v in vertex] == keys
    assert [keys[i] for i in first] == order


def test_the_install_built_the_current_fbx_library():
    """`pip install -e .` compiled ufbx and its front end in place, from these sources
    (a second library: bakecli/_c/build.py LIBRARIES)."""
    from bakecli._c import build
    from bakecli._c.library import open_fbx_library

    libraries = build.installed_libraries("fbx")
    assert libraries, f"no compiled ufbx library in {build.HERE}: run pip install -e ."
    keys = {open_fbx_library(p).bakecli_fbx_key().decode() for p in libraries}
    assert build.source_key("fbx") in keys, (keys, build.source_key("fbx"))
