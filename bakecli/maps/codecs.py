"""codecs.py: how a map kind's values are stored in each format, and read back.

Five codecs cover every kind so far, each with a family that `mapfile.read_map`
decodes by:

- `NORMALS` ("normal"): unit vectors. ``encoded`` (the default): rgb = n * 0.5 + 0.5,
  PNG as 8/16-bit linear codes, EXR as float32/half values in [0, 1]; ``raw`` (EXR only):
  the vector itself. Recorded as ``bakecli:normal_encoding`` (`NORMAL_ENCODING_TAGS`).
- `HEIGHTS` ("height"): signed object units. EXR raw; PNG (h - lo) / (hi - lo) for the
  range [lo, hi] recorded as ``bakecli:height_range`` (the bake's data range unless
  --height-range gives one, so a PNG height map needs the whole bake before it encodes).
- `UNIT` ("unit"): values in [0, 1] (fractions, masks). EXR raw; PNG linear codes
  value * (2^bits - 1).
- `COLOR` ("color"): RGB colours, linear light in [0, 1] as the bake averages them. EXR
  stores them linear (as every EXR reader takes it); PNG stores their sRGB encoding
  (IEC 61966-2-1, as colour textures are stored and every viewer and engine shows an
  untagged PNG), 8-bit codes by default. Recorded as ``bakecli:colorspace`` ("sRGB" or
  "linear"), which `decode_color` reads back.
- `SCALED` ("scaled"): a quantity mapped to [0, 1] by an affine map chosen over the whole
  asset (a position in its box, a curvature in its range), stored as `UNIT` stores (EXR
  the mapped value, unclamped; PNG its codes, clamped), decoded per channel as
  ``value = v * bakecli:value_scale[c] + bakecli:value_offset[c]`` in
  ``bakecli:value_unit``, all three recorded by the kind (`hitattrs.decode_records`).

Every family says how a stored value decodes, per channel (`Codec.decode_terms`):
``value = stored * scale + offset``, with stored the file's own number (an EXR float, a
PNG integer code), for ``bakecli info --json``'s ``decode`` entry and for scripts; a
colour map's value is its stored encoding in [0, 1] (sRGB in a PNG: not linear light).

Row 0 is the top of the texture (v = 1) in every array and file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import InputError

if TYPE_CHECKING:  # imported by settings.py (so by `bakecli --help`): numpy on first use
    import numpy as np

#: How normal maps store their vectors: encoded rgb = n * 0.5 + 0.5 (the default, in every
#: format, as engines and Blender decode any image) or the raw vector (EXR only).
NORMAL_ENCODINGS = ("encoded", "raw")
#: The metadata key naming a normal map's encoding, and its value per setting.
NORMAL_ENCODING_KEY = "bakecli:normal_encoding"
NORMAL_ENCODING_TAGS = {"encoded": "n*0.5+0.5", "raw": "raw"}
#: Rows per chunk when encoding: bounded float temporaries for 8K maps (4 Mi values).
_CHUNK_VALUES = 1 << 22


@dataclass(frozen=True)
class DecodeTerm:
    """How one channel's stored number (an EXR float, a PNG code) decodes:
    ``value = stored * scale + offset``, in `unit`."""

    scale: float
    offset: float
    unit: str

    def as_dict(self) -> dict[str, Any]:
        return {"scale": self.scale, "offset": self.offset, "unit": self.unit}


#: What a normal map's decoded channels are.
NORMAL_UNIT = "unit vector component (not renormalised)"


@dataclass(frozen=True)
class Codec:
    """How one family of map values is stored (see the module docstring).

    family : "normal", "height", "unit", "scaled" or "color": what `mapfile.read_map`
        decodes the file as.
    exr_bits : the EXR bits per channel a map of this family is written with when the
        bake names no --bit-depth: 32 (float), or 16 (half) for colour maps, whose
        sources are mostly 8-bit colours (the ID palette always; vertex colours and
        textures usually). Half keeps 11 significant bits (relative error at most
        2^-11 = 4.9e-4): the linear value of every 8-bit sRGB code, rounded to half,
        encodes back to that code (tests/test_texture_transfer.py), while a 16-bit or
        float source loses what lies below that (a 16-bit code comes back within 10 of
        65535); --bit-depth 32 keeps float. A 2048 colour map costs about half the CPU
        to compress as half (0.40 against 0.68-0.73 s for bench/map_cost.py's maps).
    """

    family: str
    exr_bits: int = 32

    def bit_depth(self, fmt: str, given: int | None) -> int:
        """The bits per channel of a map of this codec in `fmt`: `given` (the bake's
        --bit-depth), else PNG 16 or this family's `exr_bits`."""
        if given:
            return int(given)
        return self.exr_bits if fmt == "exr" else 16

    def encode(self, data: np.ndarray, fmt: str, bit_depth: int, *,
               normal_encoding: str = "encoded",
               height_range: tuple[float, float] | None = None
               ) -> tuple[np.ndarray, dict[str, Any]]:
        """(stored pixels, the ``bakecli:`` attributes the encoding adds) for `data`,
        (H, W, 3) vectors or (H, W) values, in `fmt` ("exr"/"png") at `bit_depth`."""
        import numpy as np

        from ..imagefile import quantize

        if self.family == "normal":
            if fmt == "png" and normal_encoding != "encoded":
                raise InputError(f"--normal-encoding {normal_encoding} applies to EXR "
                                 "output, and this writes PNG")
            return (encode_normals(data, fmt, bit_depth, normal_encoding),
                    {"normal_encoding": NORMAL_ENCODING_TAGS[normal_encoding]})
        if self.family == "color":
            space = "linear" if fmt == "exr" else "sRGB"
            if fmt == "exr":
                return data.astype(np.float16 if bit_depth == 16 else np.float32,
                                   copy=False), {"colorspace": space}
            return srgb_codes(data, bit_depth), {"colorspace": space}
        if fmt == "exr":
            return data.astype(np.float16 if bit_depth == 16 else np.float32, copy=False), {}
        if self.family in ("unit", "scaled"):
            return quantize(data, bit_depth), {}
        if height_range is None:
            raise ValueError("a PNG height map needs its height_range")
        lo, hi = height_range
        return (quantize(data, bit_depth, 1.0 / (hi - lo), -lo / (hi - lo)),
                {"height_range": [lo, hi]})

    def decode_terms(self, meta: dict[str, str], is_float: bool, bits: int,
                     channels: int, units: str | None = None) -> list[DecodeTerm]:
        """Per channel (the first `channels`), how a stored number decodes (see the module
        docstring), from the file's metadata `meta` (``bakecli:`` attributes as strings):
        normals their components (``n*0.5+0.5`` or raw), heights object units (a PNG by
        its ``bakecli:height_range``; without one its codes over 2^bits - 1, unit
        "normalised"), unit maps their values in [0, 1] (`units`, the kind's, names
        them), scaled maps their recorded quantity, colour maps their stored encoding in
        [0, 1] as ``bakecli:colorspace`` names it (PNG sRGB by default, EXR linear: sRGB
        is not affine, so the value is the encoded colour, which `decode_color` turns
        into linear light). `bits` the integer depth (0: float).
        Raises `InputError` (without a file name) for a scaled map whose terms are
        missing or malformed."""
        import json

        code = 1.0 if is_float else 1.0 / float((1 << bits) - 1)
        if self.family == "normal":
            tag = meta.get(NORMAL_ENCODING_KEY)
            raw = tag == NORMAL_ENCODING_TAGS["raw"] or (tag is None and is_float)
            term = DecodeTerm(1.0, 0.0, NORMAL_UNIT) if raw else DecodeTerm(
                2.0 * code, -1.0, NORMAL_UNIT)
            return [term] * channels
        if self.family == "height":
            if is_float:
                return [DecodeTerm(1.0, 0.0, "object units, positive outward")] * channels
            if "bakecli:height_range" not in meta:
                return [DecodeTerm(code, 0.0, "normalised (no bakecli:height_range)")
                        ] * channels
            try:
                lo, hi = (float(x) for x in json.loads(meta["bakecli:height_range"]))
            except (ValueError, TypeError):
                raise InputError("bakecli:height_range is not [lo, hi]") from None
            return [DecodeTerm(code * (hi - lo), lo, "object units, positive outward")
                    ] * channels
        if self.family == "unit":
            return [DecodeTerm(code, 0.0, units or "unit interval")] * channels
        if self.family == "color":  # its stored encoding (``bakecli:colorspace``)
            space = meta.get(COLORSPACE_KEY, "linear" if is_float else "sRGB")
            return [DecodeTerm(code, 0.0, f"{space} colour in [0, 1]")] * channels
        try:
            scale = [float(x) for x in json.loads(meta["bakecli:value_scale"])]
            offset = [float(x) for x in json.loads(meta["bakecli:value_offset"])]
            unit = str(meta["bakecli:value_unit"])
        except (KeyError, ValueError, TypeError):
            raise InputError("a scaled map without bakecli:value_scale, value_offset and "
                             "value_unit (lists of numbers, one per channel)") from None
        if len(scale) != channels or len(offset) != channels:
            raise InputError(f"bakecli:value_scale and value_offset hold {len(scale)} and "
                             f"{len(offset)} numbers for {channels} channels")
        return [DecodeTerm(code * s, o, unit) for s, o in zip(scale, offset, strict=True)]

    def needs_whole_map(self, fmt: str, height_range: tuple[float, float] | None) -> bool:
        """True when the encoding depends on the whole map (a PNG height map without a
        given range takes the bake's data range), so it cannot be written in bands."""
        return self.family == "height" and fmt == "png" and height_range is None


NORMALS = Codec("normal")
HEIGHTS = Codec("height")
UNIT = Codec("unit")
SCALED = Codec("scaled")
COLOR = Codec("color", exr_bits=16)
#: The metadata key naming a colour map's colour space (`COLOR`).
COLORSPACE_KEY = "bakecli:colorspace"


def srgb_to_linear(c):
    """sRGB-encoded values in [0, 1] -> linear light (IEC 61966-2-1): c / 12.92 up to
    0.04045, else ((c + 0.055) / 1.055) ^ 2.4. float64 in, float64 out (any shape)."""
    import numpy as np

    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0.04045) + 0.055) / 1.055)
                    ** 2.4)


def srgb_codes_to_linear(codes, top: int = 255):
    """`srgb_to_linear(codes / top)` of integer codes (any shape), through a table of every
    code: the same float64 values, one gather instead of a power per value."""
    import numpy as np

    return srgb_to_linear(np.arange(top + 1, dtype=np.float64) / top)[codes]


def srgb_to_linear_of_colors(c):
    """`srgb_to_linear` of colours (float64, any shape), by the table of
    `srgb_codes_to_linear` when every value is an 8-bit code over 255 in [0, 1] (a PLY's
    or OBJ's 8-bit colours, as loaded), else by the formula: the same values either
    way."""
    import numpy as np

    c = np.asarray(c, np.float64)
    codes = np.rint(c * 255.0)
    if (c.size and codes.min() >= 0 and codes.max() <= 255
            and np.array_equal(codes / 255.0, c)):
        return srgb_codes_to_linear(codes.astype(np.intp))
    return srgb_to_linear(c)  # colours outside [0, 1] too (an OBJ's are as written)


def linear_to_srgb(x):
    """Linear light in [0, 1] -> its sRGB encoding (the inverse of `srgb_to_linear`):
    12.92 x up to 0.0031308, else 1.055 x ^ (1 / 2.4) - 0.055; values clipped to [0, 1]
    first. Any shape; float64."""
    import numpy as np

    x = np.clip(np.asarray(x, np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x,
                    1.055 * np.maximum(x, 0.0031308) ** (1 / 2.4) - 0.055)


def srgb_codes(linear: np.ndarray, bit_depth: int) -> np.ndarray:
    """(H, W, 3) linear RGB -> uint8/uint16 codes of its sRGB encoding, in row chunks
    (bounded temporaries at 8K)."""
    import numpy as np

    from ..imagefile import quantize

    out = np.empty(linear.shape, np.uint8 if bit_depth == 8 else np.uint16)
    rows = max(1, _CHUNK_VALUES // max(1, linear[0].size)) if linear.ndim else 1
    for r in range(0, max(1, len(linear)), rows):
        out[r: r + rows] = quantize(linear_to_srgb(linear[r: r + rows]), bit_depth)
    return out


def decode_color(pixels: np.ndarray, is_float: bool, colorspace: str | None) -> np.ndarray:
    """Stored pixels of a `COLOR` map -> (H, W, 3) float32 linear RGB: codes over
    2^bits - 1, sRGB-decoded unless ``bakecli:colorspace`` says "linear"; floats as they
    are unless it says "sRGB"."""
    import numpy as np

    rgb = pixels[..., :3]
    if not is_float:
        rgb = rgb.astype(np.float64) / float(np.iinfo(rgb.dtype).max)
        return (rgb if colorspace == "linear" else srgb_to_linear(rgb)).astype(np.float32)
    rgb = rgb.astype(np.float64)
    return (srgb_to_linear(rgb) if colorspace == "sRGB" else rgb).astype(np.float32)


def encode_normals(normals: np.ndarray, fmt: str, bit_depth: int,
                   encoding: str = "encoded") -> np.ndarray:
    """(H, W, 3) vectors -> the stored pixel values for `fmt`, `bit_depth` and `encoding`.

    PNG: uint8/uint16 codes of n * 0.5 + 0.5 (only "encoded" is possible). EXR: float32
    (32) or float16 (16) of n * 0.5 + 0.5 ("encoded"), or of n itself ("raw"). The encoded
    float is computed in float32 and rounded once to the stored type, in row chunks.
    """
    import numpy as np

    from ..imagefile import quantize

    if encoding not in NORMAL_ENCODINGS:
        raise ValueError(f"encoding must be one of {NORMAL_ENCODINGS}, got {encoding!r}")
    if fmt != "exr":
        if encoding != "encoded":
            raise ValueError("integer images hold encoded normals only")
        return quantize(normals, bit_depth, 0.5, 0.5)
    dtype = np.float16 if bit_depth == 16 else np.float32
    if encoding == "raw":
        return normals.astype(dtype, copy=False)
    out = np.empty(normals.shape, dtype)
    rows = max(1, _CHUNK_VALUES // max(1, normals[0].size)) if normals.ndim else 1
    for r in range(0, max(1, len(normals)), rows):
        chunk = normals[r: r + rows].astype(np.float32) * np.float32(0.5)
        chunk += np.float32(0.5)
        out[r: r + rows] = chunk
    return out


def decode_normals(pixels: np.ndarray, is_float: bool, encoding: str) -> np.ndarray:
    """Stored pixel values (file dtype: float, or uint8/uint16 codes) -> (H, W, 3) float32
    vectors, not renormalised: ``2 * c - 1`` for encoded values c in [0, 1], the values
    themselves for raw ones."""
    import numpy as np

    rgb = pixels[..., :3]
    if not is_float:
        top = np.float32(np.iinfo(rgb.dtype).max)
        return rgb.astype(np.float32) / top * np.float32(2) - np.float32(1)
    rgb = rgb.astype(np.float32)
    if encoding == "raw":
        return rgb
    return rgb * np.float32(2) - np.float32(1)


def decode_unit(plane: np.ndarray, is_float: bool) -> np.ndarray:
    """Stored values of a `UNIT` map (float, or uint8/uint16 codes) -> (H, W) float32 in
    [0, 1]: codes divided by 2^bits - 1, floats as they are."""
    import numpy as np

    if is_float:
        return plane.astype(np.float32)
    return (plane.astype(np.float64) / float(np.iinfo(plane.dtype).max)).astype(np.float32)
