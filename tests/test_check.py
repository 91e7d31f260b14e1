"""bakecli check: figures against hand-computed differences, exit codes, the heat map, and
the CI workflow (bake, perturb the high-poly, bake again: check fails; unchanged: passes
and the files are byte-identical)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from analytic import heightfield_pair
from clitools import run_main

from bakecli.compare import angle_error, compare_maps, heat_colors, load_map
from bakecli.errors import InputError
from bakecli.imagefile import quantize, read_image, write_image
from bakecli.mapfile import bake_metadata, write_map
from bakecli.mesh.meshio import MeshArrays, write_mesh

SCHEMA = Path(__file__).resolve().parents[1] / "bakecli" / "schemas" / "check.json"
N = 64




def rotate_y(n: np.ndarray, degrees: float) -> np.ndarray:
    a = math.radians(degrees)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    return (n @ rot.T).astype(np.float32)


def object_maps(block: int, degrees: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference: every texel the unit normal (0.3, 0, 1)/|.|; baked: the same but a
    `block` x 8 texel block rotated by `degrees` about y."""
    n = np.array([0.3, 0.0, 1.0]) / math.hypot(0.3, 1.0)
    ref = np.tile(n.astype(np.float32), (N, N, 1))
    baked = ref.copy()
    baked[10:10 + block, 20:28] = rotate_y(baked[10:10 + block, 20:28], degrees)
    return baked, ref


def write_normals(path: Path, normals: np.ndarray, fmt: str, bits: int,
                  name: str = "normal-object") -> Path:
    return write_map(path, name, normals, fmt=fmt, bit_depth=bits, settings_json="{}")


def test_angle_error_hand_values():
    x = np.array([1.0, 0, 0])
    assert angle_error(x, np.array([1.0, 1.0, 0]) / math.sqrt(2)) == pytest.approx(45, abs=1e-4)
    assert angle_error(x, -x) == pytest.approx(180)
    # atan2 form: a 1e-4 rad difference is resolved (arccos of the dot would give 0)
    e = 1e-4
    tiny = angle_error(x, np.array([math.cos(e), math.sin(e), 0]))
    assert tiny == pytest.approx(math.degrees(e), rel=1e-3)
    # not normalised inputs: the angle of the directions
    assert angle_error(2 * x, np.array([0, 3.0, 0])) == pytest.approx(90)


@pytest.mark.parametrize("fmt,bits,tol", [("exr", 32, 1e-3), ("png", 16, 0.01)])
def test_figures_match_hand_computed(tmp_path, fmt, bits, tol):
    # 64 of 4096 texels (1.5625%) 5 degrees off: mean = 5 * 64 / 4096, p99 and max = 5
    baked, ref = object_maps(8, 5.0)
    a = load_map(write_normals(tmp_path / f"a.{fmt}", baked, fmt, bits))
    b = load_map(write_normals(tmp_path / f"b.{fmt}", ref, fmt, bits))
    cmp = compare_maps(a, b)
    st = cmp.stats
    assert st["kind"] == "normal" and st["texels"] == N * N
    assert st["mean"] == pytest.approx(5 * 64 / 4096, abs=tol)
    assert st["max"] == pytest.approx(5, abs=tol)
    assert st["p99"] == pytest.approx(5, abs=tol)
    assert not cmp.ok and st["failed"] == [f"p99 {st['p99']:.4g} > 3 degrees"]
    # 32 texels (0.78%): the 99th percentile falls among the equal texels
    baked, ref = object_maps(4, 5.0)
    a = load_map(write_normals(tmp_path / f"c.{fmt}", baked, fmt, bits))
    cmp = compare_maps(a, b)
    assert cmp.stats["p99"] == pytest.approx(0, abs=tol)
    assert cmp.stats["mean"] == pytest.approx(5 * 32 / 4096, abs=tol)
    assert cmp.ok
    assert not compare_maps(a, b, max_mean_deg=0.01).ok


def test_background_texels_are_not_compared(tmp_path):
    # tangent-space maps: (0, 0, 1) where no UV lies; a PNG stores it as codes 128, 128, 255
    ref = np.zeros((N, N, 3), np.float32)
    ref[..., 2] = 1.0
    baked = ref.copy()
    t = np.array([0.6, 0.0, 0.8], np.float32)  # perpendicular to y: turns by 1 degree
    ref[:, :16] = t  # 16 columns of detail in the reference
    baked[:, :16] = rotate_y(ref[:, :16], 1.0)
    for fmt, bits in (("png", 8), ("exr", 16)):
        a = load_map(write_normals(tmp_path / f"a.{fmt}", baked, fmt, bits, "normal-tangent"))
        b = load_map(write_normals(tmp_path / f"b.{fmt}", ref, fmt, bits, "normal-tangent"))
        st = compare_maps(a, b).stats
        assert st["texels"] == N * 16
        assert st["mean"] == pytest.approx(1.0, abs=0.35 if bits == 8 else 0.05)  # half: ~0.03 deg


def write_heights(path: Path, heights: np.ndarray, lo: float, hi: float) -> Path:
    meta = bake_metadata("height", "{}", {"height_range": [lo, hi]})
    return write_image(path, quantize((heights - lo) / (hi - lo), 16), meta)


def test_height_png_decodes_through_its_range(tmp_path):
    rng = np.random.default_rng(1)
    heights = rng.uniform(-0.1, 0.3, (N, N)).astype(np.float32)
    m = load_map(write_heights(tmp_path / "h.png", heights, -0.1, 0.3))
    assert m.kind == "height"
    assert np.abs(m.values - heights).max() <= 0.4 / 65535 * 0.5 + 1e-7
    # against the float original in an EXR: within quantisation, and within the default
    # limit (1% of the reference's span)
    exr = load_map(write_image(tmp_path / "h.exr", heights, bake_metadata("height", "{}")))
    cmp = compare_maps(m, exr)
    assert cmp.ok and cmp.stats["max"] <= 0.4 / 65535
    assert cmp.stats["limits"]["p99"] == pytest.approx(0.01 * np.ptp(heights), rel=1e-5)
    # 2% of the texels 0.05 higher: p99 = 0.05, over an explicit 0.01
    raised = heights.copy()
    raised[:2, :41] += 0.05  # 82 texels, 2.0%
    cmp = compare_maps(load_map(write_image(tmp_path / "r.exr", raised)), exr,
                       max_height_err=0.01)
    assert cmp.stats["p99"] == pytest.approx(0.05, abs=1e-6) and not cmp.ok
    assert cmp.stats["mean"] == pytest.approx(0.05 * 82 / (N * N), rel=1e-4)


def test_mask_from_mesh_limits_the_compared_texels(tmp_path, capsys):
    baked, ref = object_maps(0, 0.0)
    baked[:, 32:] = rotate_y(baked[:, 32:], 20.0)  # the right half differs a lot
    a = write_normals(tmp_path / "a.exr", baked, "exr", 32)
    b = write_normals(tmp_path / "b.exr", ref, "exr", 32)
    code, out, err = run_main(["check", a, b], capsys)
    assert code == 1 and "FAILED" in out and "differs from" in err
    # a mesh whose UVs cover the left half, u in [0, 0.5]: exactly 32 texel columns
    left = MeshArrays(np.array([[0, 0, 0], [0.5, 0, 0], [0.5, 1, 0], [0, 1, 0]], float),
                      np.array([[0, 1, 2], [0, 2, 3]]), None,
                      np.array([[0, 0], [0.5, 0], [0.5, 1], [0, 1]], float))
    mesh = write_mesh(left, tmp_path / "left.obj")
    code, out, err = run_main(["check", a, b, "--mask-from", mesh, "--json"], capsys)
    doc = json.loads(out)
    jsonschema.validate(doc, json.loads(SCHEMA.read_text()))
    assert code == 0 and doc["ok"] and doc["texels"] == N * 32 and doc["max"] < 1e-3


def test_input_errors_exit_2(tmp_path, capsys):
    baked, ref = object_maps(8, 5.0)
    a = write_normals(tmp_path / "a.exr", baked, "exr", 32)
    small = write_normals(tmp_path / "small.exr", ref[:32, :32], "exr", 32)
    code, _, err = run_main(["check", a, small], capsys)
    assert code == 2 and "size 64x64 differs from the reference's 32x32" in err
    code, _, err = run_main(["check", a, tmp_path / "missing.exr"], capsys)
    assert code == 2 and "missing.exr: image file does not exist" in err
    heights = write_image(tmp_path / "h.exr", ref[..., 0], bake_metadata("height", "{}"))
    code, _, err = run_main(["check", a, heights], capsys)
    assert code == 2 and "cannot be compared" in err
    tangent = write_normals(tmp_path / "t.exr", ref, "exr", 32, "normal-tangent")
    with pytest.raises(InputError, match="normal-object"):
        compare_maps(load_map(a), load_map(tangent))


def test_heatmap_shows_where_maps_differ(tmp_path, capsys):
    baked, ref = object_maps(8, 5.0)
    a = write_normals(tmp_path / "a.exr", baked, "exr", 32)
    b = write_normals(tmp_path / "b.exr", ref, "exr", 32)
    heat = tmp_path / "heat" / "diff.png"
    code, out, _ = run_main(["check", a, b, "--heatmap", heat], capsys)
    assert code == 1 and str(heat) in out
    pixels, meta, _ = read_image(heat)
    assert pixels.shape == (N, N, 3) and pixels.dtype == np.uint8
    hot = heat_colors(np.array([5.0]), np.array([True]), 3.0)[0]  # over the p99 limit
    cold = heat_colors(np.array([0.0]), np.array([True]), 3.0)[0]
    block = np.zeros((N, N), bool)
    block[10:18, 20:28] = True
    assert (pixels[block] == hot).all() and (pixels[~block] == cold).all()
    assert not (hot == cold).all()
    assert json.loads(meta["bakecli:heat_scale"]) == [0.0, 3.0]
    assert sorted(p.name for p in heat.parent.iterdir()) == ["diff.png"]  # no temp files


def write_pair(folder: Path, amplitude: float) -> tuple[Path, Path]:
    low, high, _, _ = heightfield_pair(n=121, amplitude=amplitude)
    folder.mkdir(parents=True, exist_ok=True)
    return write_mesh(low, folder / "quad_low.obj"), write_mesh(high, folder / "quad_high.ply")


def test_ci_workflow_detects_a_regression(tmp_path, capsys):
    low, high = write_pair(tmp_path / "src", 0.02)
    bump_low, bump_high = write_pair(tmp_path / "bumped", 0.02 * 1.3)
    flags = ["--size", 64, "--samples", 1, "--maps", "normal-tangent,height", "--format",
             "png", "--threads", 1]
    assert run_main(["bake", low, high, "-o", tmp_path / "ref", *flags], capsys)[0] == 0
    assert run_main(["bake", low, high, "-o", tmp_path / "again", *flags[:-1], 2],
                    capsys)[0] == 0
    assert run_main(["bake", bump_low, bump_high, "-o", tmp_path / "new", *flags],
                    capsys)[0] == 0
    for m in ("normal_tangent", "height"):
        ref = tmp_path / "ref" / f"quad_low_{m}.png"
        same = tmp_path / "again" / f"quad_low_{m}.png"
        assert same.read_bytes() == ref.read_bytes()
        code, out, _ = run_main(["check", same, ref, "--mask-from", low, "--json"], capsys)
        doc = json.loads(out)
        assert code == 0 and doc["ok"] and doc["max"] == 0 and doc["texels"] == 64 * 64
        code, out, err = run_main(["check", tmp_path / "new" / f"quad_low_{m}.png", ref,
                                   "--mask-from", low, "--json"], capsys)
        doc = json.loads(out)
        assert code == 1 and not doc["ok"] and doc["failed"], (m, doc)
        assert "differs from" in err
    # the bumps' slope grew 1.3x: about 3 degrees on average between the normal maps
    assert run_main(["check", tmp_path / "new" / "quad_low_normal_tangent.png",
                     tmp_path / "ref" / "quad_low_normal_tangent.png", "--max-mean-deg", 10,
                     "--max-p99-deg", 10], capsys)[0] == 0


def test_a_half_colour_map_passes_against_the_float_one_it_rounds(tmp_path):
    """A one-colour map stored as half (the colour maps' EXR default) against the same
    map stored as float: the 1% span limit is 0 there, and the half's one-step floor
    (`compare.half_step`) lets the rounding pass; a real difference still fails."""
    from bakecli.compare import compare_maps
    from bakecli.mapfile import read_map, write_map

    values = np.full((8, 8, 3), [0.2, 0.4, 0.7], np.float32)
    full = write_map(tmp_path / "f.exr", "texture", values, fmt="exr", bit_depth=32,
                     settings_json="{}")
    half = write_map(tmp_path / "h.exr", "texture", values, fmt="exr", bit_depth=16,
                     settings_json="{}")
    other = write_map(tmp_path / "o.exr", "texture", values * 1.01, fmt="exr",
                      bit_depth=16, settings_json="{}")
    ok = compare_maps(read_map(half), read_map(full), mask=np.ones((8, 8), bool))
    assert ok.stats["ok"] and 0 < ok.stats["p99"] <= ok.stats["limits"]["p99"]
    bad = compare_maps(read_map(other), read_map(full), mask=np.ones((8, 8), bool))
    assert not bad.stats["ok"]
