"""--exr-compression: every codec is lossless, recorded in the metadata, and refused with
PNG output (where it would be silently ignored)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from analytic import heightfield_pair
from clitools import run_main

import bakecli
from bakecli.imagefile import read_image
from bakecli.mapfile import encode_normals, stored_settings
from bakecli.settings import EXR_COMPRESSIONS


@pytest.fixture(scope="module")
def pair():
    low, high, _, _ = heightfield_pair(n=101)
    return low, high


@pytest.mark.parametrize("codec", EXR_COMPRESSIONS)
def test_every_codec_reads_back_exactly(pair, codec, tmp_path):
    low, high = pair
    result = bakecli.bake(low, high, bakecli.BakeSettings(size=64, samples=1,
                                                          exr_compression=codec),
                          out_dir=tmp_path)
    assert len(result.files) == 3
    for name, path in zip(result.settings.maps, result.files, strict=True):
        pixels, meta, is_float = read_image(path)
        assert is_float
        stored = pixels[..., 0] if name == "height" else pixels[..., :3]
        expected = result.maps[name] if name == "height" else encode_normals(
            result.maps[name], "exr", 32)
        assert np.array_equal(stored, expected), (codec, name)  # lossless
        assert stored_settings(meta)["exr_compression"] == codec
        assert meta.get("compression", codec) == codec


def test_uncompressed_files_are_the_largest(pair, tmp_path):
    low, high = pair
    sizes = {}
    for codec in ("none", "zip"):
        out = tmp_path / codec
        result = bakecli.bake(low, high, bakecli.BakeSettings(
            size=64, samples=1, maps=("normal-object",), exr_compression=codec), out_dir=out)
        sizes[codec] = (out / result.files[0].rsplit("/", 1)[-1]).stat().st_size
    assert sizes["none"] > 64 * 64 * 3 * 4  # every float stored as it is
    assert sizes["zip"] < sizes["none"]


def test_codec_with_png_output_is_a_usage_error(tmp_path, capsys):
    low = tmp_path / "quad_low.obj"
    low.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    code, out, err = run_main(["bake", str(low), str(low), "-o", str(tmp_path / "o"),
                               "--format", "png", "--exr-compression", "piz"], capsys)
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--exr-compression piz applies to EXR" in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_height2normal_writes_the_chosen_codec(tmp_path, capsys):
    heights = np.random.default_rng(0).random((32, 32)).astype(np.float32)
    src = tmp_path / "h.exr"
    from bakecli.imagefile import write_image

    write_image(src, heights)
    outs = {}
    for codec in ("rle", "zip"):
        out = tmp_path / f"n_{codec}.exr"
        code, _, err = run_main(["height2normal", str(src), "-o", str(out),
                                 "--exr-compression", codec], capsys)
        assert code == 0, err
        pixels, meta, _ = read_image(out)
        assert json.loads(meta["bakecli:settings"])["exr_compression"] == codec
        outs[codec] = pixels
    assert np.array_equal(outs["rle"], outs["zip"])
