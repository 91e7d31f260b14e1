"""Tests for bakecli.heightmap and `bakecli height2normal`: analytic agreement, the
central-difference formula by hand, borders, +V, channels, PNG/EXR reading, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from bakecli.cli.main import cli
from bakecli.heightmap import height_to_normal, read_height_map
from bakecli.imagefile import quantize, read_image, write_image
from bakecli.mapfile import encode_normals

sys.path.insert(0, str(Path(__file__).parent))
from analytic import angle_deg  # noqa: E402

BAKECLI = Path(sys.executable).parent / "bakecli"


def texel_centres(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) of every texel centre, (H, W) each: row 0 is the top (v near 1)."""
    u = (np.arange(width) + 0.5) / width
    v = 1.0 - (np.arange(height) + 0.5) / height
    return np.meshgrid(u, v)


def analytic_case(width: int, height: int, amplitude: float = 0.02, waves: float = 2.0):
    """h = A sin(k x) cos(k y) on the UV square at texel centres, and its true normals."""
    k = 2 * np.pi * waves
    x, y = texel_centres(width, height)
    h = amplitude * np.sin(k * x) * np.cos(k * y)
    hx = amplitude * k * np.cos(k * x) * np.cos(k * y)
    hy = -amplitude * k * np.sin(k * x) * np.sin(k * y)
    n = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
    return h, n / np.linalg.norm(n, axis=-1, keepdims=True)


def expected(dhdx: list, dhdy: list) -> np.ndarray:
    """Unit normals normalize(-dh/dx, -dh/dy, 1) from hand-written derivatives."""
    gx, gy = np.array(dhdx, float), np.array(dhdy, float)
    n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


# ---------------------------------------------------------------- analytic agreement

@pytest.mark.parametrize("method,bound", [("central", 0.008), ("sobel", 0.02)])
def test_analytic_height_field_through_exr(tmp_path: Path, method: str, bound: float) -> None:
    """A sampled sin*cos field written as EXR agrees with its analytic normals (slopes up to
    14 degrees). Measured at 256x256, 4 texels from the borders: central 0.0038 deg mean
    (0.0054 max), sobel 0.0095 (0.0136); the issue asks < 0.5 deg, the bounds asserted are
    about twice what was measured."""
    h, truth = analytic_case(256, 256)
    path = write_image(tmp_path / "h.exr", h.astype(np.float32))
    height, info = read_height_map(path)
    assert info.units == "object" and info.is_float
    n = height_to_normal(height, method=method, wrap=False)
    err = angle_deg(n.astype(np.float64), truth)[4:-4, 4:-4]  # away from the borders
    assert err.mean() < 0.5
    assert err.mean() < bound, f"{method}: mean {err.mean():.4f} deg"
    # wrapped borders are as good as the inside: the field is periodic on the UV square
    nw = height_to_normal(height, method=method, wrap=True)
    assert angle_deg(nw.astype(np.float64), truth).mean() < bound


@pytest.mark.parametrize("method", ["central", "sobel"])
def test_second_order_convergence(method: str) -> None:
    """Both stencils are second order: halving the texel size divides the error by ~4
    (measured 3.99 for both from 128 to 256)."""
    errors = []
    for size in (128, 256):
        h, truth = analytic_case(size, size)
        n = height_to_normal(h, method=method, wrap=True)
        errors.append(angle_deg(n.astype(np.float64), truth).mean())
    assert 3.7 < errors[0] / errors[1] < 4.3, errors


def test_analytic_field_with_extent_and_strength() -> None:
    """A 2 x 1 unit non-square map: dx = 2 / W, dy = 1 / H; strength scales the heights."""
    w, hgt = 256, 128
    x, y = texel_centres(w, hgt)
    X, Y = 2.0 * x, 1.0 * y  # object-space coordinates of texel centres
    k = 2 * np.pi
    h = 0.01 * np.sin(k * X) * np.cos(k * Y)  # one wave per unit: periodic on the extent
    hx = 3 * 0.01 * k * np.cos(k * X) * np.cos(k * Y)
    hy = -3 * 0.01 * k * np.sin(k * X) * np.sin(k * Y)
    truth = np.stack([-hx, -hy, np.ones_like(hx)], -1)
    truth /= np.linalg.norm(truth, axis=-1, keepdims=True)
    n = height_to_normal(h, strength=3.0, extent=(2.0, 1.0), wrap=True)
    err = angle_deg(n.astype(np.float64), truth)
    assert err.mean() < 0.05 and err.max() < 0.1


# ---------------------------------------------------------------- by hand

# 3 rows x 4 columns; extent (4, 6) object units: dx = 1, dy = 2 (2dx = 2, 2dy = 4)
HAND = np.array([[0, 2, 4, 8],
                 [1, 3, 9, 5],
                 [6, 2, 0, 4]], float)


def test_central_differences_by_hand_clamp() -> None:
    """Every texel against derivatives worked out by hand: dh/dx = (right - left) / 2,
    dh/dy = (above - below) / 4; a clamped border repeats the edge texel."""
    dhdx = [[1, 2, 3, 2],
            [1, 4, 1, -2],
            [-2, -3, 1, 2]]
    dhdy = [[-0.25, -0.25, -1.25, 0.75],
            [-1.5, 0, 1, 1],
            [-1.25, 0.25, 2.25, 0.25]]
    n = height_to_normal(HAND, extent=(4.0, 6.0), wrap=False)
    np.testing.assert_allclose(n, expected(dhdx, dhdy), rtol=0, atol=1e-7)


def test_central_differences_by_hand_wrap() -> None:
    """The same image with periodic neighbours: column -1 is column 3, row -1 is row 2."""
    dhdx = [[-3, 2, 3, -2],
            [-1, 4, 1, -4],
            [-1, -3, 1, 3]]
    dhdy = [[1.25, -0.25, -2.25, -0.25],
            [-1.5, 0, 1, 1],
            [0.25, 0.25, 1.25, -0.75]]
    n = height_to_normal(HAND, extent=(4.0, 6.0), wrap=True)
    np.testing.assert_allclose(n, expected(dhdx, dhdy), rtol=0, atol=1e-7)


def test_sobel_by_hand() -> None:
    """Texel (1, 1): gx = (4 + 2*9 + 0) - (0 + 2*1 + 6) = 14, / 8dx = 1.75;
    gy = (0 + 2*2 + 4) - (6 + 2*2 + 0) = -2 (top row minus bottom row), / 8dy = -0.125."""
    n = height_to_normal(HAND, extent=(4.0, 6.0), method="sobel", wrap=False)
    np.testing.assert_allclose(n[1, 1], expected(1.75, -0.125), rtol=0, atol=1e-7)


def test_plus_v_is_up_the_image() -> None:
    """Heights rising towards row 0 (+V) tilt the normal towards -V: n.y < 0 (OpenGL),
    and the exact value from dh/dy = +1 per unit (default extent: dy = 1/4)."""
    ramp = np.repeat(np.array([[3.0], [2.0], [1.0], [0.0]]), 4, axis=1) * 0.25  # h = v
    n = height_to_normal(ramp, wrap=False)
    inner = n[1:-1]
    np.testing.assert_allclose(inner, np.broadcast_to(expected(0.0, 1.0), inner.shape),
                               atol=1e-7)
    assert (inner[..., 1] < 0).all()
    # the DirectX map has green pointing the other way
    assert (height_to_normal(ramp, y_down=True, wrap=False)[1:-1, :, 1] > 0).all()
    # and heights rising in u (h = u) tilt it towards -U
    ramp_u = ramp.T[:, ::-1]
    assert (height_to_normal(ramp_u, wrap=False)[:, 1:-1, 0] < 0).all()


def test_y_down_flips_green_exactly() -> None:
    h, _ = analytic_case(32, 16)
    a = height_to_normal(h, method="sobel")
    b = height_to_normal(h, method="sobel", y_down=True)
    np.testing.assert_array_equal(b[..., 1], -a[..., 1])
    np.testing.assert_array_equal(b[..., [0, 2]], a[..., [0, 2]])


def test_flat_and_zero_strength() -> None:
    h, _ = analytic_case(16, 16)
    for n in (height_to_normal(np.full((5, 7), 3.5)), height_to_normal(h, strength=0.0)):
        np.testing.assert_array_equal(n, np.broadcast_to([0, 0, 1], n.shape).astype(np.float32))


# ---------------------------------------------------------------- reading

@pytest.mark.parametrize("bits", [8, 16])
def test_integer_png_reads_as_unit_range(tmp_path: Path, bits: int) -> None:
    """An 8/16-bit PNG holds codes / (2^bits - 1); strength multiplies them."""
    rng = np.random.default_rng(1)
    top = (1 << bits) - 1
    codes = rng.integers(0, top + 1, (12, 10)).astype(np.uint8 if bits == 8 else np.uint16)
    path = write_image(tmp_path / "h.png", codes)
    height, info = read_height_map(path)
    assert info.units == "normalised" and info.bits == bits
    np.testing.assert_allclose(height, codes / top, atol=1e-7)
    np.testing.assert_allclose(height_to_normal(height, strength=0.2),
                               height_to_normal(codes / top * 0.2), atol=1e-6)


def test_bake_png_height_range_maps_back_to_object_units(tmp_path: Path) -> None:
    codes = np.array([[0, 65535], [32768, 16384]], np.uint16)
    meta = {"bakecli:height_range": json.dumps([-0.02, 0.06])}
    path = write_image(tmp_path / "h.png", codes, meta)
    height, info = read_height_map(path)
    assert info.units == "object" and info.height_range == (-0.02, 0.06)
    np.testing.assert_allclose(height, -0.02 + codes / 65535 * 0.08, atol=1e-8)


def test_rgb_png_uses_first_channel(tmp_path: Path) -> None:
    px = np.zeros((3, 3, 3), np.uint8)
    px[..., 0] = 255
    height, _ = read_height_map(write_image(tmp_path / "h.png", px))
    np.testing.assert_array_equal(height, np.ones((3, 3), np.float32))


# ---------------------------------------------------------------- CLI

def test_cli_round_trip_exr_and_png(tmp_path: Path) -> None:
    """The CLI writes what the library computes: EXR bit for bit, PNG within 16-bit
    quantisation; metadata holds the conversion's settings."""
    h, _ = analytic_case(64, 32)
    src = write_image(tmp_path / "h.exr", h.astype(np.float32))
    lib = height_to_normal(h.astype(np.float32), strength=2.5, wrap=True, method="sobel",
                           extent=(2.0, 1.0), y_down=True)
    runner = CliRunner()
    for name in ("n.exr", "n.png"):
        out = tmp_path / name
        res = runner.invoke(cli, ["height2normal", str(src), "-o", str(out), "--strength", "2.5",
                                  "--wrap", "--method", "sobel", "--extent", "2x1", "--y-down"])
        assert res.exit_code == 0, res.output
        pixels, meta, is_float = read_image(out)
        assert meta["bakecli:map"] == "normal-tangent"
        assert meta["bakecli:convention"] == "directx-y-down"
        settings = json.loads(meta["bakecli:settings"])
        assert settings["strength"] == 2.5 and settings["method"] == "sobel"
        assert settings["wrap"] is True and settings["extent"] == [2.0, 1.0]
        if is_float:
            assert name.endswith(".exr") and settings["bit_depth"] == 32
            np.testing.assert_array_equal(pixels, encode_normals(lib, "exr", 32))
            assert meta["bakecli:normal_encoding"] == "n*0.5+0.5"
        else:
            assert name.endswith(".png") and pixels.dtype == np.uint16
            np.testing.assert_array_equal(pixels, quantize(lib * 0.5 + 0.5, 16))


def test_cli_8bit_png_input_and_output(tmp_path: Path) -> None:
    codes = (np.arange(64).reshape(8, 8) * 4).astype(np.uint8)
    src = write_image(tmp_path / "h.png", codes)
    out = tmp_path / "n.png"
    res = CliRunner().invoke(cli, ["height2normal", str(src), "-o", str(out), "--strength",
                                   "0.1", "--bit-depth", "8"])
    assert res.exit_code == 0, res.output
    pixels, _, _ = read_image(out)
    lib = height_to_normal(codes / 255.0 * 0.1)
    assert pixels.dtype == np.uint8
    np.testing.assert_array_equal(pixels, quantize(lib * 0.5 + 0.5, 8))


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BAKECLI), *args], capture_output=True, text=True, timeout=60)


def test_cli_missing_file_exit_2_one_line(tmp_path: Path) -> None:
    missing = tmp_path / "nope.exr"
    res = _run("height2normal", str(missing), "-o", str(tmp_path / "n.png"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0] and lines[0].startswith("bakecli: error")
    assert not (tmp_path / "n.png").exists()


def test_cli_bad_options_exit_2(tmp_path: Path) -> None:
    src = write_image(tmp_path / "h.exr", np.zeros((4, 4), np.float32))
    for extra in (["-o", str(tmp_path / "n.tga")],
                  ["-o", str(tmp_path / "n.png"), "--format", "exr"],
                  ["-o", str(tmp_path / "n.png"), "--bit-depth", "32"],
                  ["-o", str(tmp_path / "n.png"), "--extent", "0x1"]):
        res = _run("height2normal", str(src), *extra)
        assert res.returncode == 2, (extra, res.stderr)
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_agrees_with_the_bakes_tangent_normal_map() -> None:
    """height2normal of a baked height map is the bake's own MikkTSpace tangent-space map
    (the heightfield quad: T = +U, B = +V), so both use one +V convention. Measured at
    128^2: mean 0.016 deg, max 0.031 deg; with green flipped the mean would be 11.5 deg."""
    from analytic import heightfield_pair

    from bakecli import bake
    from bakecli.settings import BakeSettings

    low, high, _, _ = heightfield_pair()
    result = bake(low, high, BakeSettings(size=128, samples=1, format="exr",
                                          maps=("normal-tangent", "height")))
    n = height_to_normal(result.maps["height"], wrap=True)
    err = angle_deg(n.astype(np.float64), result.maps["normal-tangent"].astype(np.float64))
    assert err.mean() < 0.04 and err.max() < 0.1, (err.mean(), err.max())
