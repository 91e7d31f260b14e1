"""The opacity map (bakecli/maps/kinds/opacity.py): the fraction of each texel's rays that
hit the high-poly, against the fraction of its sample points that lie over it.

The low-poly is a flat square at z = 0 with UVs equal to its x, y over [0.1, 0.9]^2; the
high-poly is the same plane cut off at x = EDGE, so a ray (straight down, the plane's
normal) hits exactly when its sample lies at x < EDGE. A texel's truth is then the
fraction of its covered sample points (`rasterize.sample_offsets`) with x < EDGE:
computed here from the sample pattern, not by the bake.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from clitools import run_main

from bakecli import BakeSettings, bake
from bakecli.mapfile import read_map
from bakecli.mesh.meshio import MeshArrays, write_mesh
from bakecli.rasterize import sample_offsets

SIZE = 64
LO, HI = 0.1, 0.9  # the low-poly's extent, = its UVs
EDGE = 0.5 + 0.3 / SIZE  # the high-poly's edge, through the texels of one column


def square(x0: float, x1: float, y0: float, y1: float) -> MeshArrays:
    """The square [x0, x1] x [y0, y1] at z = 0, normal +z, uv = (x, y)."""
    p = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
    return MeshArrays(p, np.array([[0, 1, 2], [0, 2, 3]]), np.tile([0.0, 0.0, 1.0], (4, 1)),
                      p[:, :2].copy())


def truth(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(expected opacity, covered) per texel, (SIZE, SIZE): of the texel's sample points
    inside the low-poly's UVs, the fraction at x < EDGE (0 where none is inside)."""
    off = sample_offsets(samples)  # (S, 2) texel coordinates (column, row) in [0, 1)
    col, row = np.meshgrid(np.arange(SIZE), np.arange(SIZE))
    u = (col[..., None] + off[:, 0]) / SIZE
    v = 1.0 - (row[..., None] + off[:, 1]) / SIZE
    inside = (u > LO) & (u < HI) & (v > LO) & (v < HI)
    cast = inside.sum(axis=-1)
    hits = (inside & (u < EDGE)).sum(axis=-1)
    out = np.zeros((SIZE, SIZE), np.float32)
    np.divide(hits, cast, out=out, where=cast > 0, casting="unsafe")
    return out, cast > 0


@pytest.fixture(scope="module")
def pair() -> tuple[MeshArrays, MeshArrays]:
    return square(LO, HI, LO, HI), square(0.0, EDGE, 0.0, 1.0)


@pytest.mark.parametrize("samples", [1, 4, 16])
def test_opacity_is_the_fraction_of_rays_over_the_high_poly(pair, samples) -> None:
    low, high = pair
    result = bake(low, high, BakeSettings(size=SIZE, samples=samples,
                                          maps=("opacity", "normal-object"), padding=3))
    opacity = result.maps["opacity"]
    expected, covered = truth(samples)
    assert np.array_equal(covered, result.covered)
    np.testing.assert_array_equal(opacity[covered], expected[covered])
    fractional = (expected > 0) & (expected < 1)
    assert fractional.any() == (samples > 1)  # the edge column is cut at 1 spp by none
    # misses inside the island stay 0 (padding fills from covered texels, misses too) ...
    assert (opacity[covered & (expected == 0)] == 0).all()
    assert (covered & (expected == 0)).sum() > SIZE  # ... and there are many of them
    # ... while a map padded from its hits fills them from their neighbours
    assert np.abs(result.maps["normal-object"][covered & (expected == 0)]).sum() > 0
    # outside the island, padding carries the edge texels outward: 1 beside the covered
    # half, 0 beside the missed half
    left = slice(int(LO * SIZE) - 3, int(LO * SIZE))
    right = slice(int(np.ceil(HI * SIZE)), int(np.ceil(HI * SIZE)) + 3)
    rows = slice(int((1 - HI) * SIZE) + 2, int((1 - LO) * SIZE) - 2)
    assert (opacity[rows, left] == 1).all()
    assert (opacity[rows, right] == 0).all()


def test_the_files_decode_to_the_baked_fractions(pair, tmp_path, capsys) -> None:
    """The CLI (streaming) writes EXR values equal to the library's and PNG codes within
    half a code; read_map, info and check read the map as a unit-interval map."""
    low, high = pair
    write_mesh(low, tmp_path / "plane_low.obj")
    write_mesh(high, tmp_path / "plane_high.obj")
    lib = bake(low, high, BakeSettings(size=SIZE, samples=4, maps=("opacity",)))
    lib = lib.maps["opacity"]
    for fmt, tol in (("exr", 0.0), ("png", 0.5 / 65535)):
        out = tmp_path / fmt
        code, _, err = run_main(["-q", "bake", tmp_path / "plane_low.obj",
                                 tmp_path / "plane_high.obj", "-o", out, "--size", SIZE,
                                 "--maps", "opacity", "--format", fmt], capsys)
        assert code == 0, err
        path = out / f"plane_low_opacity.{fmt}"
        m = read_map(path)
        assert (m.kind, m.map_name) == ("unit", "opacity")
        assert m.units == "fraction of the texel's rays that hit the high-poly"
        np.testing.assert_allclose(m.values, lib, rtol=0, atol=tol)
        assert json.loads(m.meta["bakecli:front"]) > 0 and "bakecli:convention" not in m.meta
        code, out_json, err = run_main(["info", path, "--json"], capsys)
        assert code == 0, err
        doc = json.loads(out_json)
        assert doc["kind"] == "unit"
        assert doc["decoded_ranges"] == {"value": [float(lib.min()), float(lib.max())]}
        code, out_json, err = run_main(["check", path, path, "--json"], capsys)
        assert code == 0, err
        assert json.loads(out_json)["units"] == "unit interval"


def test_streamed_in_bands_and_staged_it_is_the_same_map(pair, tmp_path, capsys,
                                                         monkeypatch) -> None:
    """Written band by band (bands of 24 rows, tiles of 5: padding's covered-texel
    sources cross both) it is the map baked whole, and the staged path (--hit nearest,
    or no fused pass) bakes it bit for bit as the fused pass does."""
    from bakecli import mapstream, plan, tiles

    low, high = pair
    write_mesh(low, tmp_path / "plane_low.obj")
    write_mesh(high, tmp_path / "plane_high.obj")
    settings = BakeSettings(size=SIZE, samples=9, maps=("opacity",), padding=6)
    whole = bake(low, high, settings).maps["opacity"]
    monkeypatch.setattr(tiles, "FUSED_PASS", False)
    assert np.array_equal(bake(low, high, settings).maps["opacity"], whole)
    assert np.array_equal(bake(low, high, settings.replace(hit="nearest")).maps["opacity"],
                          whole)
    monkeypatch.setattr(tiles, "FUSED_PASS", True)
    monkeypatch.setattr(mapstream, "BAND_ROWS", 24)
    monkeypatch.setattr(plan, "TILE_SAMPLES", 5 * SIZE * 9)
    for fmt, depth, tol in (("exr", "32", 0.0), ("png", "8", 0.5 / 255 + 1e-7)):
        code, _, err = run_main(["-q", "bake", tmp_path / "plane_low.obj",
                                 tmp_path / "plane_high.obj", "-o", tmp_path / fmt,
                                 "--size", SIZE, "--samples", "9", "--maps", "opacity",
                                 "--padding", "6", "--format", fmt, "--bit-depth", depth],
                                capsys)
        assert code == 0, err
        m = read_map(tmp_path / fmt / f"plane_low_opacity.{fmt}")
        np.testing.assert_allclose(m.values, whole, rtol=0, atol=tol)
        code, out, err = run_main(["check", tmp_path / fmt / f"plane_low_opacity.{fmt}",
                                   tmp_path / fmt / f"plane_low_opacity.{fmt}"], capsys)
        assert code == 0 and "unit interval" in out, out + err
