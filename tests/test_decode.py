"""`bakecli info --json MAP`'s ``decode`` entry, for every map kind in every format: a
script that knows nothing of bakecli decodes a map as ``value = stored * scale + offset``
per channel, stored being the file's own number (an EXR float, a PNG integer code).

Two truths are checked. The terms reproduce what bakecli's own reader decodes
(`mapfile.read_map`: normal components, object-unit heights, unit values, the scaled
kinds' quantities, the colour kinds' colours) for every kind and format; and the same
bake written as 32-bit EXR (which stores the values themselves: raw normals, object-unit
heights, unit values, linear colours) and as 16- and 8-bit PNG decodes, through the PNG's
own terms, to the EXR's values within the PNG's quantisation.

A colour map (id, vertex-color, texture) in a PNG stores the sRGB encoding of its linear
colours, which no affine term undoes: its terms give that encoding in [0, 1] (their unit
names the colour space, ``bakecli:colorspace``), so a PNG colour map's terms are compared
against the sRGB encoding (IEC 61966-2-1) of the reader's / the EXR's linear values, not
against the linear values themselves.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from analytic import heightfield_pair
from clitools import run_main

from bakecli import BakeSettings, bake
from bakecli.imagefile import read_image, write_image
from bakecli.info import describe_map
from bakecli.mapfile import read_map
from bakecli.maps import KINDS
from bakecli.maps.codecs import linear_to_srgb

FORMATS = {"exr32-raw": dict(format="exr", bit_depth=32, normal_encoding="raw"),
           "exr32": dict(format="exr", bit_depth=32), "exr16": dict(format="exr", bit_depth=16),
           "png16": dict(format="png", bit_depth=16), "png8": dict(format="png", bit_depth=8)}


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """Every kind baked once per format (the height field, 32 x 32, 1 sample; its
    high-poly given random sRGB vertex colours, UVs and a random sRGB colour texture for
    the colour kinds)."""
    low, high, _, _ = heightfield_pair(n=41)
    rng = np.random.default_rng(24)
    high.colors = np.c_[rng.uniform(0, 1, (len(high.positions), 3)),
                        np.ones(len(high.positions))]
    high.uvs = (high.positions[:, :2] + 0.1) / 1.2
    texture = tmp_path_factory.mktemp("texture") / "albedo.png"
    write_image(texture, rng.integers(0, 256, (16, 16, 3)).astype(np.uint8))
    out = {}
    for name, fmt in FORMATS.items():
        folder = tmp_path_factory.mktemp(name)
        result = bake(low, high, BakeSettings(size=32, samples=1, maps=tuple(KINDS),
                                              ao_rays=4, texture=str(texture), **fmt),
                      out_dir=folder, keep_maps=False)
        out[name] = dict(zip(KINDS, result.files[:len(KINDS)], strict=True))
    return out


def decoded_by_terms(path) -> np.ndarray:
    """(H, W, C) float64: the stored pixels decoded by info's ``decode`` entry only."""
    info = describe_map(path)
    terms = info["decode"]["channels"]
    pixels, _, _ = read_image(path)
    assert list(terms) == info["channels"][:len(terms)]
    return np.stack([pixels[..., i].astype(np.float64) * t["scale"] + t["offset"]
                     for i, t in enumerate(terms.values())], axis=-1)


def srgb_stored(path) -> bool:
    """Whether the map at `path` is a colour map that stores its colours sRGB-encoded
    (``bakecli:colorspace`` "sRGB": the PNG colour maps); its terms then decode the
    encoding, and name it."""
    info = describe_map(path)
    if info.get("kind") != "color":
        return False
    space = info["bakecli"]["colorspace"]
    units = {t["unit"] for t in info["decode"]["channels"].values()}
    assert units == {f"{space} colour in [0, 1]"}, (path, units)
    return space == "sRGB"


def test_colour_maps_store_srgb_in_png_and_linear_in_exr(baked):
    """The colour kinds' maps record their colour space: sRGB in every PNG, linear in every
    EXR (what `srgb_stored` relies on)."""
    colour = [k for k in KINDS if KINDS[k].codec.family == "color"]
    assert {"id", "vertex-color", "texture"} <= set(colour)
    for fmt in FORMATS:
        for kind in colour:
            assert srgb_stored(baked[fmt][kind]) == fmt.startswith("png"), (kind, fmt)


@pytest.mark.parametrize("fmt", sorted(FORMATS))
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_decode_terms_give_what_the_reader_decodes(baked, kind, fmt):
    path = baked[fmt][kind]
    m = read_map(path)
    values = m.values.reshape(m.values.shape[:2] + (-1,)).astype(np.float64)
    if srgb_stored(path):  # the reader's linear colours, sRGB-encoded as the PNG stores
        values = linear_to_srgb(values)
    by_terms = decoded_by_terms(path)
    assert by_terms.shape == values.shape
    tol = 1e-6 * max(1.0, float(np.abs(values).max()))
    assert np.abs(by_terms - values).max() <= tol, (kind, fmt)


@pytest.mark.parametrize("fmt", ["png16", "png8", "exr16"])
@pytest.mark.parametrize("kind", sorted(KINDS))
def test_stored_codes_decode_to_the_float_values(baked, kind, fmt):
    truth = read_map(baked["exr32-raw" if KINDS[kind].codec.family == "normal"
                           else "exr32"][kind])
    t = truth.values.reshape(truth.values.shape[:2] + (-1,)).astype(np.float64)
    if srgb_stored(baked[fmt][kind]):  # the EXR's linear colours as a PNG encodes them
        t = linear_to_srgb(t)
    got = decoded_by_terms(baked[fmt][kind])
    info = describe_map(baked[fmt][kind])
    # one code (or a half float's rounding) of each channel's scale
    step = [abs(c["scale"]) * (1.0 if fmt.startswith("png") else 2.0 ** -10)
            * (1.0 if fmt.startswith("png") else max(1.0, float(np.abs(t).max())))
            for c in info["decode"]["channels"].values()]
    fg = truth.foreground()
    err = np.abs(got - t)[fg]
    assert fg.any()
    assert (err <= 0.5 * np.asarray(step) + 1e-7).all(), (kind, fmt, err.max(), step)


def test_info_json_carries_the_decode_entry(baked, capsys):
    code, out, _ = run_main(["info", "--json", baked["png8"]["position"]], capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["kind"] == "scaled"
    assert doc["decode"]["stored"] == "uint8 code"
    assert doc["decode"]["formula"] == "value = stored * scale + offset"
    box = doc["bakecli"]["position_box"]
    # the document's keys are sorted: "channels" (a list) gives the channels' order
    for axis, name in enumerate(doc["channels"]):
        term = doc["decode"]["channels"][name]
        assert term["unit"] == "object units"
        assert term["offset"] == pytest.approx(box[axis])
        assert term["scale"] * 255 == pytest.approx(box[axis + 3] - box[axis])
