"""mapfile.py: what a map file means. The one place that encodes, labels and decodes maps.

Every writer of a normal or height map goes through `write_map`, and every reader
(convert, check, info, preview, displace, height2normal) through `read_map`, so the
encodings below are decided here and nowhere else. `imagefile` moves the pixels
(OpenImageIO, atomic writes); this module says what the pixels stand for.

Encodings
---------
- Normal maps (tangent and object space), ``bakecli:normal_encoding`` in the metadata:

  * ``n*0.5+0.5`` (`normal_encoding="encoded"`, the default): rgb = n * 0.5 + 0.5, as
    every engine, Blender's Normal Map node and Blender's own bake expect, also in EXR.
    PNG stores it as 8/16-bit linear codes, EXR as float32 or half values in [0, 1].
  * ``raw`` (EXR only): the unit vector itself, components in [-1, 1].

  A map without the key was written before the key existed: an EXR (float) one holds the
  raw vector and a PNG (integer) one is encoded, which is how such maps were written.
- Height maps: EXR holds signed object units (raw, never encoded); PNG holds
  (h - lo) / (hi - lo) for the range [lo, hi] stored as ``bakecli:height_range``.
- Row 0 of every array and file is the top of the texture (v = 1).

Conventions read from the metadata (`MapFile` fields): the map kind (``bakecli:map``),
tangent-space green direction (``y_down`` in the settings, else ``bakecli:convention``)
and bitangent (``bakecli:bitangent``). Decoded vectors keep the file's green direction;
callers that transform them pass `MapFile.y_down` on.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .imagefile import bake_metadata, quantize, read_image, stored_settings, write_image
from .settings import NORMAL_ENCODINGS, TANGENT_BASES

log = logging.getLogger("bakecli")

#: The metadata key naming a normal map's encoding, and its value per setting.
NORMAL_ENCODING_KEY = "bakecli:normal_encoding"
NORMAL_ENCODING_TAGS = {"encoded": "n*0.5+0.5", "raw": "raw"}
_TAG_ENCODINGS = {tag: name for name, tag in NORMAL_ENCODING_TAGS.items()}
#: Rows per chunk when encoding: bounded float temporaries for 8K maps (4 Mi values).
_CHUNK_VALUES = 1 << 22


def normal_encoding(meta: dict[str, str], is_float: bool,
                    path: str | os.PathLike | None = None) -> str:
    """"encoded" or "raw": how the normal map with attributes `meta` stores its vectors.

    The ``bakecli:normal_encoding`` key decides; without it (a map written before the key
    existed, or by another tool) float files are raw and integer files encoded. Raises
    `InputError` naming `path` for an unknown value, or "raw" in an integer file.
    """
    tag = meta.get(NORMAL_ENCODING_KEY)
    if tag is None:
        return "raw" if is_float else "encoded"
    encoding = _TAG_ENCODINGS.get(tag)
    if encoding is None:
        raise InputError(f"{NORMAL_ENCODING_KEY} {tag!r} is not one of "
                         f"{', '.join(NORMAL_ENCODING_TAGS.values())}", path)
    if encoding == "raw" and not is_float:
        raise InputError(f"{NORMAL_ENCODING_KEY} raw in an integer image (raw vectors "
                         "need float pixels)", path)
    return encoding


def encode_normals(normals: np.ndarray, fmt: str, bit_depth: int,
                   encoding: str = "encoded") -> np.ndarray:
    """(H, W, 3) vectors -> the stored pixel values for `fmt`, `bit_depth` and `encoding`.

    PNG: uint8/uint16 codes of n * 0.5 + 0.5 (only "encoded" is possible). EXR: float32
    (32) or float16 (16) of n * 0.5 + 0.5 ("encoded"), or of n itself ("raw"). The encoded
    float is computed in float32 and rounded once to the stored type, in row chunks.
    """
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
    rgb = pixels[..., :3]
    if not is_float:
        top = np.float32(np.iinfo(rgb.dtype).max)
        return rgb.astype(np.float32) / top * np.float32(2) - np.float32(1)
    rgb = rgb.astype(np.float32)
    if encoding == "raw":
        return rgb
    return rgb * np.float32(2) - np.float32(1)


@dataclass
class MapFile:
    """A map file decoded into what it means.

    values : (H, W, 3) float32 normal vectors (not renormalised, the file's green
        direction) or (H, W) float32 heights: object units, or codes in [0, 1] for an
        8/16-bit map without ``bakecli:height_range`` (`units` "normalised").
    kind : "normal" or "height".
    map_name : ``bakecli:map`` ("normal-tangent", "normal-object", "height"), or "".
    meta : every attribute of the file, as strings; `settings` the parsed bake settings.
    is_float : float pixels (EXR); `bits` the integer bit depth (8, 16), 0 for float.
    encoding : "encoded" or "raw" for normal maps (see `normal_encoding`), None for heights.
    units : heights' units, "object" or "normalised"; `height_range` the PNG's [lo, hi].
    space : "tangent" or "object" (normal maps; "tangent" when the metadata does not say).
    y_down, bitangent : the tangent-space conventions the metadata records (OpenGL and
        per-pixel when it records none).
    tangent_basis : ``bakecli:tangent_basis`` when it names one of
        `settings.TANGENT_BASES`, else "mikktspace".
    """

    values: np.ndarray
    kind: str
    map_name: str
    meta: dict[str, str]
    path: str
    is_float: bool
    bits: int
    encoding: str | None = None
    units: str = "object"
    height_range: tuple[float, float] | None = None
    space: str = "tangent"
    y_down: bool = False
    bitangent: str = "per-pixel"
    tangent_basis: str = "mikktspace"
    settings: dict[str, Any] = field(default_factory=dict)

    def stored(self, value: np.ndarray | float) -> np.ndarray:
        """`value` (a vector or a height) as this file would store and decode it: the
        bake's background after the file's quantisation, for instance."""
        if self.kind == "normal":
            px = encode_normals(np.asarray(value, np.float32)[None, None],
                                "exr" if self.is_float else "png", self.bits or 32,
                                self.encoding or "encoded")
            return decode_normals(px, self.is_float, self.encoding or "encoded")[0, 0]
        if self.is_float:
            return np.float32(value)
        lo, hi = self.height_range or (0.0, 1.0)
        code = quantize(np.float64((float(value) - lo) / (hi - lo)), self.bits)
        return np.float32(lo + float(code) / ((1 << self.bits) - 1) * (hi - lo))


def read_map(path: str | os.PathLike, kind: str | None = None) -> MapFile:
    """Read a normal or height map and decode it by its metadata (see the module docstring).

    kind : "normal" or "height" to insist on one (an `InputError` for the other), None
        to take it from ``bakecli:map``, else from the channel count (3 or 4: normal, 1:
        height).

    Raises `InputError` naming the file when it is missing, unreadable, of the wrong kind,
    or carries metadata that contradicts its pixels.
    """
    pixels, meta, is_float = read_image(path)
    map_name = meta.get("bakecli:map", "")
    channels = pixels.shape[-1]
    if map_name.startswith("normal"):
        found = "normal"
    elif map_name == "height":
        found = "height"
    elif map_name:
        raise InputError(f"a {map_name!r} map is neither a normal nor a height map", path)
    elif kind is not None:
        found = kind
    elif channels in (3, 4):
        found = "normal"
    elif channels == 1:
        found = "height"
    else:
        raise InputError(f"{channels} channels: neither a normal map (3) nor a height map "
                         "(1)", path)
    if kind is not None and found != kind:
        raise InputError(f"map is a {map_name} map, not a {kind} map", path)
    bits = 0 if is_float else 8 * pixels.dtype.itemsize
    settings = stored_settings(meta)
    if found == "normal":
        if channels < 3:
            raise InputError(f"a normal map needs 3 channels, this one has {channels}", path)
        encoding = normal_encoding(meta, is_float, path)
        conv = meta.get("bakecli:convention", "")
        y_down = settings.get("y_down")
        bitangent = meta.get("bakecli:bitangent", settings.get("bitangent"))
        basis = meta.get("bakecli:tangent_basis", settings.get("tangent_basis"))
        return MapFile(
            decode_normals(pixels, is_float, encoding), "normal", map_name, meta, str(path),
            is_float, bits, encoding=encoding,
            space="object" if map_name == "normal-object" else "tangent",
            y_down=bool(y_down) if isinstance(y_down, bool) else conv.startswith("directx"),
            bitangent=bitangent if bitangent in ("per-pixel", "per-vertex") else "per-pixel",
            tangent_basis=basis if basis in TANGENT_BASES else "mikktspace",
            settings=settings)
    plane = pixels[..., 0]
    height_range = None
    units = "object"
    if is_float:
        height = plane.astype(np.float32)
    else:
        height = plane.astype(np.float64) / float((1 << bits) - 1)
        units = "normalised"
        if "bakecli:height_range" in meta:
            height_range = _height_range(meta, path)
            lo, hi = height_range
            height = lo + height * (hi - lo)
            units = "object"
        height = height.astype(np.float32)
    return MapFile(height, "height", map_name, meta, str(path), is_float, bits,
                   units=units, height_range=height_range, settings=settings)


def _height_range(meta: dict[str, str], path: str | os.PathLike) -> tuple[float, float]:
    """[lo, hi] object units that PNG codes 0 and 1 stand for (``bakecli:height_range``)."""
    raw = meta["bakecli:height_range"]
    try:
        lo, hi = (float(x) for x in json.loads(raw))
    except (ValueError, TypeError):
        raise InputError(f"bakecli:height_range {raw!r} is not [lo, hi]", path) from None
    if not hi > lo:
        raise InputError(f"bakecli:height_range {raw!r} is empty", path)
    return lo, hi


def encode_map(
    map_name: str,
    data: np.ndarray,
    *,
    fmt: str,
    bit_depth: int,
    settings_json: str,
    extra: dict[str, Any] | None = None,
    normal_encoding: str = "encoded",
    height_range: tuple[float, float] | None = None,
) -> tuple[np.ndarray, dict[str, str]]:
    """The stored pixels and the metadata of one map (see `write_map` for the
    parameters): what `write_map` writes, also for maps that go elsewhere (the texture
    embedded in an --export-tangents glb)."""
    extra = dict(extra or {})
    if map_name == "height":
        if fmt == "png":
            if height_range is None:
                raise ValueError("a PNG height map needs its height_range")
            lo, hi = height_range
            extra["height_range"] = [lo, hi]
            pixels = quantize(data, bit_depth, 1.0 / (hi - lo), -lo / (hi - lo))
        else:
            pixels = data.astype(np.float16 if bit_depth == 16 else np.float32, copy=False)
    else:
        if fmt == "png" and normal_encoding != "encoded":
            raise InputError(f"--normal-encoding {normal_encoding} applies to EXR output, "
                             "and this writes PNG")
        extra["normal_encoding"] = NORMAL_ENCODING_TAGS[normal_encoding]
        pixels = encode_normals(data, fmt, bit_depth, normal_encoding)
    return pixels, bake_metadata(map_name, settings_json, extra)


def write_map(
    path: str | os.PathLike,
    map_name: str,
    data: np.ndarray,
    *,
    fmt: str,
    bit_depth: int,
    settings_json: str,
    extra: dict[str, Any] | None = None,
    compression: str = "zip",
    normal_encoding: str = "encoded",
    height_range: tuple[float, float] | None = None,
) -> Path:
    """Encode and write one map with its metadata, atomically (`imagefile.write_image`).

    map_name : "normal-tangent", "normal-object" or "height".
    data : (H, W, 3) unit vectors, or (H, W) heights in object units.
    fmt, bit_depth, compression : "exr" (16/32, `compression` its codec) or "png" (8/16).
    settings_json : the bake settings, stored as ``bakecli:settings``.
    extra : more ``bakecli:`` attributes (see `imagefile.bake_metadata`).
    normal_encoding : "encoded" or "raw" (EXR only); recorded as
        ``bakecli:normal_encoding`` on every normal map.
    height_range : [lo, hi] object units a PNG height map's codes 0 and 1 stand for
        (required for a PNG height map); recorded as ``bakecli:height_range``.
    """
    pixels, meta = encode_map(map_name, data, fmt=fmt, bit_depth=bit_depth,
                              settings_json=settings_json, extra=extra,
                              normal_encoding=normal_encoding, height_range=height_range)
    return write_image(path, pixels, meta, compression=compression)
