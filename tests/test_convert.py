"""bakecli convert: object <-> tangent space with the low-poly's MikkTSpace frames.

Truth here is the bake itself and the round trip:
- converting a baked object-space map to tangent space reproduces the tangent-space map
  the same bake made (samples 1: one frame per texel), padding included;
- object -> tangent -> object differs by < 0.05 deg anywhere on the sample assets (EXR);
- the stored conventions (--target, --y-down, --bitangent) travel in the metadata, so the
  way back needs no flags; --y-down flips green exactly;
- bad input fails with one line and exit code 2.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from analytic import angle_deg
from click.testing import CliRunner

from bakecli import BakeSettings, InputError, bake
from bakecli.cli.main import cli
from bakecli.convert import convert_normal_map
from bakecli.frames import low_frames
from bakecli.imagefile import read_image
from bakecli.mapfile import BACKGROUNDS, read_map
from bakecli.mesh.meshio import load_mesh
from bakecli.normals import normalize
from bakecli.rasterize import TriangleIndex, rasterize_tile, sample_offsets, uv_to_texel
from bakecli.settings import default_padding
from bakecli.shading import object_to_tangent, tangent_to_object

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "sample_assets"
SIZE = 256
ROUND_TRIP_DEG = 0.05  # the bound


@pytest.fixture(scope="module", params=["crate", "spot"])
def sample(request, tmp_path_factory):
    """A sample pair baked to EXR at 256 (samples 1): (name, result, out folder, low file).
    spot has no UVs: the bake unwraps it and the low file is <low>_unwrapped.obj."""
    name = request.param
    out = tmp_path_factory.mktemp(name)
    result = bake(ASSETS / f"{name}_low.obj", ASSETS / f"{name}_high.ply",
                  # averaged rays: no misses, so every covered texel is its own bake
                  BakeSettings(size=SIZE, samples=1, ray_normals="averaged",
                               maps=("normal-object", "normal-tangent")),
                  out_dir=out)
    low_file = out / f"{name}_low_unwrapped.obj" if result.stats["unwrapped"] else \
        ASSETS / f"{name}_low.obj"
    return name, result, out, low_file


def has_normal(m: np.ndarray) -> np.ndarray:
    return np.linalg.norm(m, axis=-1) > 0.5


def test_object_to_tangent_reproduces_the_tangent_bake(sample):
    _, result, _, _ = sample
    obj, tan = result.maps["normal-object"], result.maps["normal-tangent"]
    assert result.stats["miss_fraction"] == 0  # so padding sources are covered texels
    converted, report = convert_normal_map(obj, result.low, "tangent")
    assert report.covered == result.covered.sum()
    filled = has_normal(obj)  # covered + padding
    assert report.covered + report.padded == filled.sum()
    assert report.padded > 0 and report.radius == default_padding((SIZE, SIZE))
    err = angle_deg(converted[filled], tan[filled])
    assert err.max() < 1e-3, err.max()  # padding texels too: same frames as the bake
    assert np.array_equal(converted[~filled], np.broadcast_to(BACKGROUNDS["normal-tangent"],
                                                              converted[~filled].shape))


@pytest.mark.parametrize("y_down,bitangent", [(False, "per-pixel"), (True, "per-pixel"),
                                              (False, "per-vertex")])
def test_round_trip_object_tangent_object(sample, y_down, bitangent):
    _, result, _, _ = sample
    obj = result.maps["normal-object"]
    tan, _ = convert_normal_map(obj, result.low, "tangent", y_down=y_down,
                                bitangent=bitangent)
    back, report = convert_normal_map(tan, result.low, "object", y_down=y_down,
                                      bitangent=bitangent)
    filled = has_normal(obj)
    err = angle_deg(back[filled], obj[filled])
    assert err.max() < ROUND_TRIP_DEG, err.max()
    assert err.max() < 1e-3  # measured ~1e-5: float32 rounding only
    assert not back[~filled].any()  # background stays (0, 0, 0)


def test_round_trip_tangent_object_tangent(sample):
    _, result, _, _ = sample
    tan = result.maps["normal-tangent"]
    obj, _ = convert_normal_map(tan, result.low, "object")
    again, _ = convert_normal_map(obj, result.low, "tangent")
    filled = has_normal(result.maps["normal-object"])
    assert angle_deg(again[filled], tan[filled]).max() < ROUND_TRIP_DEG
    # and the decoded map is the baked object-space map
    assert angle_deg(obj[filled], result.maps["normal-object"][filled]).max() < 1e-3


def test_y_down_flips_green_exactly(sample):
    _, result, _, _ = sample
    obj = result.maps["normal-object"]
    up, _ = convert_normal_map(obj, result.low, "tangent")
    down, _ = convert_normal_map(obj, result.low, "tangent", y_down=True)
    assert np.array_equal(down[..., 1], -up[..., 1])
    assert np.array_equal(down[..., [0, 2]], up[..., [0, 2]])


def test_padding_radius(sample):
    _, result, _, _ = sample
    obj = result.maps["normal-object"]
    none, report = convert_normal_map(obj, result.low, "tangent", radius=0)
    assert report.padded == 0
    assert (none[~result.covered] == np.float32([0, 0, 1])).all()
    wide, report = convert_normal_map(obj, result.low, "tangent", radius=40)
    # texels the bake never padded have no normal: background, counted as empty
    assert report.empty == report.padded - (has_normal(obj) & ~result.covered).sum()


@pytest.mark.parametrize("to", ["tangent", "object"])
@pytest.mark.parametrize("bitangent", ["per-pixel", "per-vertex"])
def test_compiled_conversion_matches_the_numpy_frames(sample, to, bitangent):
    # random directions (not only plausible normals) on the covered texels, converted by
    # the kernel and by LowFrames.frame_at + shading's transforms
    _, result, _, _ = sample
    rng = np.random.default_rng(7)
    vin = normalize(rng.normal(size=(SIZE, SIZE, 3)).reshape(-1, 3)).reshape(SIZE, SIZE, 3)
    out, _ = convert_normal_map(vin, result.low, to, bitangent=bitangent, y_down=True)
    index = TriangleIndex(uv_to_texel(result.low.uvs[result.low.faces], (SIZE, SIZE)),
                          (SIZE, SIZE))
    face, bary, _ = rasterize_tile(index, 0, SIZE, sample_offsets(1))
    rows, cols = np.nonzero(face[0] >= 0)
    N, T, B = low_frames(result.low).frame_at(face[0][rows, cols], bary[0][rows, cols],
                                              bitangent)
    v = vin[rows, cols].astype(np.float32)
    ref = (object_to_tangent if to == "tangent" else tangent_to_object)(v, N, T, B, True)
    assert angle_deg(out[rows, cols], ref).max() < 1e-3


# ------------------------------------------------------------------------------------------
# the command
# ------------------------------------------------------------------------------------------


def run(*args: str):
    return CliRunner().invoke(cli, ["convert", *map(str, args)])


def test_cli_round_trip_through_files(sample, tmp_path):
    name, result, out, low_file = sample
    src = out / f"{name}_low_normal_object.exr"
    res = run(src, low_file, "-o", tmp_path / "t.exr", "--to", "tangent", "--target",
              "unreal", "--json")
    assert res.exit_code == 0, res.output
    tan_map = read_map(tmp_path / "t.exr")
    tan, meta = tan_map.values, tan_map.meta
    assert tan_map.is_float and meta["bakecli:normal_encoding"] == "n*0.5+0.5"
    assert meta["bakecli:map"] == "normal-tangent"
    assert meta["bakecli:tangent_basis"] == "mikktspace"
    assert meta["bakecli:convention"] == "directx-y-down"
    assert meta["bakecli:bitangent"] == "per-pixel"
    # the frames rebuilt from the low-poly file are the bake's (for spot: the unwrapped
    # OBJ it wrote), so this is the bake's own tangent map with green flipped
    baked = result.maps["normal-tangent"] * np.float32([1, -1, 1])
    filled = has_normal(result.maps["normal-object"])
    assert angle_deg(tan[filled], baked[filled]).max() < 1e-3
    # back to object space: --y-down comes from the metadata, no flags needed
    res = run(tmp_path / "t.exr", low_file, "-o", tmp_path / "o.exr", "--to", "object")
    assert res.exit_code == 0, res.output
    back_map = read_map(tmp_path / "o.exr")
    back, meta = back_map.values, back_map.meta
    assert meta["bakecli:map"] == "normal-object"
    obj = result.maps["normal-object"]
    err = angle_deg(back[filled], obj[filled])
    assert err.max() < ROUND_TRIP_DEG, err.max()


def test_cli_png_input_and_output(sample, tmp_path):
    name, result, out, low_file = sample
    src = out / f"{name}_low_normal_object.exr"
    res = run(src, low_file, "-o", tmp_path / "t.png", "--to", "tangent")
    assert res.exit_code == 0, res.output
    pixels, meta, is_float = read_image(tmp_path / "t.png")
    assert not is_float and pixels.dtype == np.uint16
    assert meta["bakecli:normal_encoding"] == "n*0.5+0.5"
    res = run(tmp_path / "t.png", low_file, "-o", tmp_path / "o.exr", "--to", "object")
    assert res.exit_code == 0, res.output
    back = read_map(tmp_path / "o.exr").values
    filled = has_normal(result.maps["normal-object"])
    err = angle_deg(back[filled], result.maps["normal-object"][filled])
    assert err.max() < 0.02, err.max()  # 16-bit quantisation, twice


def test_cli_refuses_bad_input(tmp_path):
    crate = ASSETS / "crate_low.obj"
    folder = tmp_path / "bake"
    bake(crate, ASSETS / "crate_high.ply", BakeSettings(size=32, samples=1,
                                                        maps=("normal-tangent", "height")),
         out_dir=folder)
    tangent_map = folder / "crate_low_normal_tangent.exr"
    cases = [
        ((tangent_map, crate, "-o", tmp_path / "x.exr", "--to", "tangent"), "already"),
        ((folder / "crate_low_height.exr", crate, "-o", tmp_path / "x.exr", "--to", "object"),
         "height map"),
        ((tangent_map, crate, "-o", tangent_map, "--to", "object"), "overwrite"),
        ((tangent_map, crate, "-o", tmp_path / "x.exr", "--to", "object", "--format", "png"),
         "contradicts"),
        ((tangent_map, crate, "-o", tmp_path / "x.tga", "--to", "object"), "extension"),
        ((tangent_map, crate, "-o", tmp_path / "x.exr", "--to", "object", "--padding", "-1"),
         "--padding"),
    ]
    for args, words in cases:
        res = run(*args)
        assert isinstance(res.exception, InputError), (args, res.output)
        assert words in str(res.exception), (words, str(res.exception))


def test_cli_error_is_one_line_exit_2(tmp_path):
    # spot_low.obj has no UVs: there is no tangent frame to convert with
    folder = tmp_path / "bake"
    bake(ASSETS / "crate_low.obj", ASSETS / "crate_high.ply",
         BakeSettings(size=32, samples=1, maps=("normal-object",)), out_dir=folder)
    exe = Path(sys.executable).parent / "bakecli"
    proc = subprocess.run(
        [str(exe), "convert", str(folder / "crate_low_normal_object.exr"),
         str(ASSETS / "spot_low.obj"), "-o", str(tmp_path / "t.exr"), "--to", "tangent"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bakecli: error: ")
    assert "spot_low.obj" in lines[0] and "no UVs" in lines[0]
    assert not (tmp_path / "t.exr").exists()


def test_low_poly_must_cover_the_map(tmp_path):
    low = load_mesh(ASSETS / "crate_low.obj")
    low.uvs = low.uvs * 0.0 + 0.5  # every UV triangle collapsed to a point
    out, report = convert_normal_map(np.ones((16, 16, 3), np.float32), low, "tangent")
    assert report.covered == 0 and (out == np.float32([0, 0, 1])).all()
