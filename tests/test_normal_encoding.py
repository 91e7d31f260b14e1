"""Normal-map encodings (issue 13, part 1): EXR normal maps are stored rgb = n*0.5+0.5 like
the PNGs, say so in ``bakecli:normal_encoding``, and every reader decodes by that key, so
maps written before it (raw EXR vectors, no key) still convert, check and preview right.

All through the CLI, on the sample drum at 128 (one sample per texel)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from clitools import run_main

from bakecli.compare import angle_error
from bakecli.imagefile import read_image, write_image
from bakecli.mapfile import bake_metadata, encode_normals, read_map

ASSETS = Path(__file__).resolve().parent.parent / "sample_assets"
LOW = ASSETS / "drum_low.obj"
HIGH = ASSETS / "drum_high.ply"
BAKE = ["--size", "128", "--samples", "1", "--maps", "normal-object,normal-tangent"]
#: One 16-bit code, decoded: 2 / 65535 per component, and half of it from rounding.
PNG16_STEP = 2.0 / 65535


@pytest.fixture(scope="module")
def bakes(tmp_path_factory):
    """The drum baked three ways: EXR (default), PNG 16-bit, EXR --normal-encoding raw."""
    root = tmp_path_factory.mktemp("enc")
    from click.testing import CliRunner

    from bakecli.cli.main import cli

    for name, extra in (("exr", []), ("png", ["--format", "png"]),
                        ("raw", ["--normal-encoding", "raw"])):
        res = CliRunner().invoke(cli, ["bake", str(LOW), str(HIGH), "-o", str(root / name),
                                       *BAKE, *extra])
        assert res.exit_code == 0, res.output
    return root


def _file(root: Path, kind: str, name: str) -> Path:
    ext = "png" if kind == "png" else "exr"
    return root / kind / f"drum_low_{name}.{ext}"


@pytest.mark.parametrize("name", ["normal_tangent", "normal_object"])
def test_fresh_exr_is_encoded_and_decodes_to_the_png_vectors(bakes, name):
    pixels, meta, is_float = read_image(_file(bakes, "exr", name))
    assert is_float and meta["bakecli:normal_encoding"] == "n*0.5+0.5"
    assert json.loads(meta["bakecli:settings"])["normal_encoding"] == "encoded"
    assert 0.0 <= pixels.min() and pixels.max() <= 1.0  # colours, not signed vectors
    # what a shader does with any image (Blender's Normal Map node: n = 2 * colour - 1)
    shader = pixels[..., :3].astype(np.float64) * 2 - 1
    png = read_map(_file(bakes, "png", name))
    assert png.meta["bakecli:normal_encoding"] == "n*0.5+0.5"
    assert np.abs(shader - png.values).max() <= PNG16_STEP / 2 + 1e-6
    exr = read_map(_file(bakes, "exr", name))
    assert exr.encoding == "encoded"
    np.testing.assert_allclose(exr.values, shader, atol=1e-7)


@pytest.mark.parametrize("name", ["normal_tangent", "normal_object"])
def test_raw_on_request_holds_the_vector(bakes, name):
    raw = read_map(_file(bakes, "raw", name))
    assert raw.encoding == "raw" and raw.meta["bakecli:normal_encoding"] == "raw"
    pixels, _, _ = read_image(_file(bakes, "raw", name))
    np.testing.assert_array_equal(raw.values, pixels[..., :3])
    assert pixels.min() < -0.1  # signed components: really the raw vector
    encoded = read_map(_file(bakes, "exr", name))
    # n*0.5+0.5 in float32 keeps n to within 2^-24 (values below 1: one rounding)
    assert np.abs(encoded.values - raw.values).max() <= 2.0 ** -23
    np.testing.assert_array_equal(read_image(_file(bakes, "exr", name))[0],
                                  encode_normals(raw.values, "exr", 32))


def _legacy_copy(src: Path, dst: Path) -> Path:
    """`src` rewritten as bakecli wrote EXR normal maps before the encoding key: the raw
    vector, the same metadata without ``bakecli:normal_encoding``."""
    m = read_map(src)
    meta = {k: v for k, v in m.meta.items() if k.startswith("bakecli:")
            and k != "bakecli:normal_encoding"}
    extra = {k.split(":", 1)[1]: v for k, v in meta.items()
             if k not in ("bakecli:map", "bakecli:settings")}
    write_image(dst, m.values.astype(np.float32),
                bake_metadata(m.map_name, meta["bakecli:settings"], extra))
    return dst


def test_old_raw_exr_reads_as_raw(bakes, tmp_path):
    legacy = _legacy_copy(_file(bakes, "exr", "normal_tangent"), tmp_path / "old.exr")
    old = read_map(legacy)
    assert old.encoding == "raw" and "bakecli:normal_encoding" not in old.meta
    new = read_map(_file(bakes, "exr", "normal_tangent"))
    np.testing.assert_array_equal(old.values, new.values)


def test_old_raw_exr_converts_like_the_new_one(bakes, tmp_path, capsys):
    legacy = _legacy_copy(_file(bakes, "exr", "normal_object"), tmp_path / "old.exr")
    outs = {}
    for label, src in (("old", legacy), ("new", _file(bakes, "exr", "normal_object"))):
        out = tmp_path / f"{label}_t.exr"
        code, _, err = run_main(["convert", src, LOW, "-o", out, "--to", "tangent"], capsys)
        assert code == 0, err
        outs[label] = read_map(out)
        assert outs[label].encoding == "encoded"
    np.testing.assert_array_equal(outs["old"].values, outs["new"].values)
    # and the conversion is the bake's own tangent map (same frames) within float error
    baked = read_map(_file(bakes, "exr", "normal_tangent")).values
    covered = np.linalg.norm(read_map(legacy).values, axis=-1) > 0.5
    err = angle_error(outs["new"].values[covered], baked[covered])
    assert err.max() < 1e-3, err.max()


def test_check_compares_old_new_and_png_as_the_same_map(bakes, tmp_path, capsys):
    legacy = _legacy_copy(_file(bakes, "exr", "normal_tangent"), tmp_path / "old.exr")
    for other in (legacy, _file(bakes, "png", "normal_tangent"),
                  _file(bakes, "raw", "normal_tangent")):
        code, out, err = run_main(["check", _file(bakes, "exr", "normal_tangent"), other,
                                   "--json"], capsys)
        assert code == 0, err
        doc = json.loads(out)
        assert doc["ok"] and doc["max"] < 0.01, doc
    # a raw file read as colours would be far off: the decode really follows the key
    wrong = tmp_path / "mislabelled.exr"
    m = read_map(legacy)
    write_image(wrong, m.values.astype(np.float32), {**{k: v for k, v in m.meta.items()
                if k.startswith("bakecli:")}, "bakecli:normal_encoding": "n*0.5+0.5"})
    code, out, _ = run_main(["check", _file(bakes, "exr", "normal_tangent"), wrong,
                             "--json"], capsys)
    assert code == 1 and json.loads(out)["mean"] > 10


def test_info_shows_the_encoding_and_decoded_vectors(bakes, capsys):
    code, out, err = run_main(["info", _file(bakes, "exr", "normal_object"), "--json"],
                              capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["bakecli"]["normal_encoding"] == "n*0.5+0.5"
    assert all(0 <= lo and hi <= 1 for lo, hi in doc["ranges"].values())
    assert min(lo for lo, _ in doc["decoded_ranges"].values()) < -0.5


def test_preview_renders_old_new_and_png_alike(bakes, tmp_path, capsys):
    legacy = _legacy_copy(_file(bakes, "exr", "normal_tangent"), tmp_path / "old.exr")
    images = {}
    for label, src in (("old", legacy), ("new", _file(bakes, "exr", "normal_tangent")),
                       ("png", _file(bakes, "png", "normal_tangent"))):
        out = tmp_path / f"{label}.png"
        code, _, err = run_main(["preview", LOW, "--normal-map", src, "--mode", "normal",
                                 "--size", "64x64", "-o", out], capsys)
        assert code == 0, err
        images[label] = read_image(out)[0].astype(int)
    np.testing.assert_array_equal(images["old"], images["new"])
    assert np.abs(images["png"] - images["new"]).max() <= 1  # 16-bit codes, 8-bit picture
    assert images["new"].std() > 5  # a picture of something


@pytest.mark.parametrize("command", ["bake", "convert", "height2normal"])
def test_raw_with_png_output_is_a_usage_error(command, bakes, tmp_path, capsys):
    out = tmp_path / "o.png"
    args = {
        "bake": ["bake", LOW, HIGH, "-o", tmp_path / "o", "--format", "png"],
        "convert": ["convert", _file(bakes, "exr", "normal_object"), LOW, "-o", out,
                    "--to", "tangent"],
        "height2normal": ["height2normal", _file(bakes, "exr", "normal_object"), "-o", out],
    }[command]
    code, _, err = run_main([*args, "--normal-encoding", "raw"], capsys)
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--normal-encoding raw applies to EXR" in lines[0], err
    assert not out.exists() and not (tmp_path / "o").exists()


def test_manifest_and_config_take_normal_encoding(tmp_path, capsys):
    from bakecli.batch import parse_manifest
    from bakecli.errors import InputError

    jobs = parse_manifest({"job": [{"low": "l", "high": "h", "out": "o",
                                    "normal-encoding": "raw"}]}, tmp_path, "m.toml")
    assert jobs[0].settings.normal_encoding == "raw"
    with pytest.raises(InputError, match="--normal-encoding raw applies to EXR"):
        parse_manifest({"job": [{"low": "l", "high": "h", "out": "o", "format": "png",
                                 "normal-encoding": "raw"}]}, tmp_path, "m.toml")
    config = tmp_path / "bake.toml"
    config.write_text('[bake]\nnormal-encoding = "raw"\nsize = 32\nsamples = 1\n'
                      'maps = ["normal-object"]\n')
    code, _, err = run_main(["bake", LOW, HIGH, "-o", tmp_path / "c", "--config", config],
                            capsys)
    assert code == 0, err
    assert read_map(tmp_path / "c" / "drum_low_normal_object.exr").encoding == "raw"


def test_unknown_encoding_in_metadata_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.exr"
    write_image(bad, np.zeros((4, 4, 3), np.float32),
                {"bakecli:map": "normal-object", "bakecli:normal_encoding": "sqrt"})
    code, _, err = run_main(["info", bad], capsys)  # info shows it without decoding
    assert code == 0, err
    code, _, err = run_main(["check", bad, bad], capsys)
    assert code == 2 and "bad.exr" in err and "sqrt" in err and "Traceback" not in err
