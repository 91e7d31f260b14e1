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


# ------------------------------------------------- exr_problem: a written file's structure


def _written_exr(path, codec: str, stored: str, shape=(300, 170, 3)):
    """An EXR written by OpenImageIO as bakecli writes one (scanlines, one part)."""
    import OpenImageIO as oiio

    pixels = np.random.default_rng(3).random(shape).astype(np.float32)
    out = oiio.ImageOutput.create(str(path))
    spec = oiio.ImageSpec(shape[1], shape[0], shape[2], stored)
    spec.attribute("compression", codec)
    spec.attribute("bakecli:note", "x" * 300)  # a header longer than one read
    assert out.open(str(path), spec)
    for y in range(0, shape[0], 32):  # in row bands, as a streamed map is written
        assert out.write_scanlines(y, min(shape[0], y + 32), 0, pixels[y:y + 32])
    assert out.close()
    return path.read_bytes()


@pytest.mark.parametrize("stored", ["half", "float"])
@pytest.mark.parametrize("codec", EXR_COMPRESSIONS)
def test_exr_problem_passes_a_whole_file_and_fails_every_cut(codec, stored, tmp_path):
    """A complete file has no problem; the same file cut at any byte (what a full disk
    or ``ulimit -f`` leaves) has one, without a pixel decoded."""
    from bakecli.imagefile import exr_problem

    whole = _written_exr(tmp_path / "a.exr", codec, stored)
    assert exr_problem(tmp_path / "a.exr") is None
    cut = tmp_path / "cut.exr"
    sizes = sorted({0, 4, 8, 9, 40, 350, len(whole) // 3, len(whole) // 2, len(whole) - 9,
                    len(whole) - 8, len(whole) - 1}
                   | set(range(380, 420)))  # through the end of the header and the table
    for n in sizes:
        cut.write_bytes(whole[:n])
        assert exr_problem(cut) is not None, (codec, stored, n, len(whole))


def test_exr_problem_fails_an_unfilled_offset_table_and_trailing_bytes(tmp_path):
    """The table OpenEXR fills in at close left zero (the writer could not seek back),
    a chunk header overwritten, and bytes after the last chunk: each is a problem."""
    from bakecli.imagefile import exr_problem

    whole = bytearray(_written_exr(tmp_path / "a.exr", "zip", "float"))
    chunks = (300 + 15) // 16
    table = _table_start(whole)
    bad = tmp_path / "bad.exr"
    zeroed = bytearray(whole)
    zeroed[table:table + 8 * chunks] = bytes(8 * chunks)
    bad.write_bytes(bytes(zeroed))
    assert "offset table" in exr_problem(bad)
    first = int.from_bytes(whole[table:table + 8], "little")
    wrong_y = bytearray(whole)
    wrong_y[first:first + 4] = (7).to_bytes(4, "little")
    bad.write_bytes(bytes(wrong_y))
    assert "wrong header" in exr_problem(bad)
    bad.write_bytes(bytes(whole) + b"\x00" * 5)
    assert "after its last chunk" in exr_problem(bad)
    bad.write_bytes(b"not an exr at all")
    assert "not an OpenEXR file" in exr_problem(bad)


def _table_start(data: bytes) -> int:
    """Where the offset table of a single-part EXR starts: after the header's attributes
    (name, type, size, value ...) and the empty name that ends them."""
    at = 8
    while data[at] != 0:
        at = data.index(b"\x00", at) + 1  # name
        at = data.index(b"\x00", at) + 1  # type
        n = int.from_bytes(data[at:at + 4], "little")
        at += 4 + n
    return at + 1
