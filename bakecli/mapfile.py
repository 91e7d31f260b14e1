"""mapfile.py: what a map file means. The one place that labels, encodes and decodes maps.

Every writer of a map goes through `write_map` (or `encode_map`, for the bake's
streamed maps and the texture of an --export-tangents glb): the bake's maps and its
--debug-rays maps (output.py), convert and height2normal; every reader (check, info,
convert, preview, displace, height2normal: `compare.load_map`,
`heightmap.read_height_map`, `preview.read_maps`) through `read_map`. How each map
kind's values are stored is its codec's (`maps.codecs`: `MapKind.codec`); the metadata
and conventions below are decided here and nowhere else. `imagefile` moves the pixels
(OpenImageIO, atomic writes); this module says what the pixels stand for.

Encodings (`maps.codecs`)
-------------------------
- Normal maps (tangent and object space), ``bakecli:normal_encoding`` in the metadata:

  * ``n*0.5+0.5`` (`normal_encoding="encoded"`, the default): rgb = n * 0.5 + 0.5, as
    every engine, Blender's Normal Map node and Blender's own bake expect, also in EXR.
    PNG stores it as 8/16-bit linear codes, EXR as float32 or half values in [0, 1].
  * ``raw`` (EXR only): the unit vector itself, components in [-1, 1].

  A map without the key was written before the key existed: an EXR (float) one holds the
  raw vector and a PNG (integer) one is encoded, which is how such maps were written.
- Height maps: EXR holds signed object units (raw, never encoded); PNG holds
  (h - lo) / (hi - lo) for the range [lo, hi] stored as ``bakecli:height_range``.
- Unit maps (opacity): values in [0, 1]; EXR holds them, PNG linear codes.
- Scaled maps (position, curvature): a quantity mapped to [0, 1] over the whole asset,
  stored as unit maps are, decoded per channel by the ``bakecli:value_scale``,
  ``value_offset`` and ``value_unit`` it records (`maps.codecs.SCALED`).
- Every map decodes per channel as ``value = stored * scale + offset`` (stored: the
  file's float or integer code; `MapFile.decode_terms`, ``bakecli info --json``'s
  ``decode``), the same terms `read_map` decodes a scaled map by.
- Row 0 of every array and file is the top of the texture (v = 1).
- Background: what a texel no UV triangle covers holds (`BACKGROUNDS`, each kind's
  `MapKind.background`): (0, 0, 0) in an object-space map, (0, 0, 1) "no detail" in a
  tangent-space one, height 0, opacity 0.

Conventions: a baked or converted tangent-space map records the green direction as
``bakecli:convention`` (``opengl-y-up`` or ``directx-y-down``), the bitangent as
``bakecli:bitangent`` and the basis as ``bakecli:tangent_basis`` (a height2normal map:
its convention, and the UV square's frame as its basis); `conventions_metadata` writes
them and `read_map` reads them back with `recorded_conventions`, the attribute first and
the stored bake settings (``y_down``, ``bitangent``, ``tangent_basis``) second, for maps
without the attribute.
Decoded vectors keep the file's green direction; callers that transform them pass
`MapFile.y_down` on.

Metadata: ``bakecli:map`` (the map's name), ``bakecli:settings`` (what made it, compact
JSON with sorted keys) and the ``bakecli:`` attributes above (`bake_metadata`). Other
images bakecli writes (the check heat map, the preview picture) are pictures for people,
not maps: they go through `imagefile.write_image` directly.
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
from .imagefile import DECODE_BYTES_PER_TEXEL, quantize, read_image, write_image
from .maps import KINDS, kind_of
from .maps.codecs import (
    NORMAL_ENCODING_KEY,
    NORMAL_ENCODING_TAGS,
    Codec,
    DecodeTerm,
    decode_color,
    decode_normals,
    decode_unit,
    encode_normals,
)
from .settings import BITANGENT_MODES, TANGENT_BASES, check_height_range

log = logging.getLogger("bakecli")

#: What a texel no UV triangle covers holds, per map kind (`MapKind.background`): the
#: object-space "no normal", the tangent-space "no detail" (the unperturbed surface
#: normal), height 0 (on the low-poly). The bake leaves it where no ray reached and
#: padding did not fill.
BACKGROUNDS: dict[str, tuple[float, ...] | float] = {
    name: kind.background_value for name, kind in KINDS.items()}
#: The normal map of each space ("tangent", "object").
NORMAL_MAP_OF_SPACE = {k.space: name for name, k in KINDS.items()
                       if k.space and not k.secondary}
_TAG_ENCODINGS = {tag: name for name, tag in NORMAL_ENCODING_TAGS.items()}
#: ``bakecli:convention`` of a tangent-space map, by its green direction (y_down).
CONVENTION_TAGS = {False: "opengl-y-up", True: "directx-y-down"}


def bake_metadata(map_name: str, settings_json: str, extra: dict | None = None) -> dict[str, str]:
    """The attributes every written map carries: ``bakecli:map`` (its name),
    ``bakecli:settings`` (`settings_json`) and ``bakecli:<key>`` for each key of `extra`
    (strings as they are, other values as JSON)."""
    meta = {"bakecli:map": map_name, "bakecli:settings": settings_json}
    for key, value in sorted((extra or {}).items()):
        meta[f"bakecli:{key}"] = value if isinstance(value, str) else json.dumps(value)
    return meta


def stored_settings(meta: dict[str, str]) -> dict:
    """The bake settings a map stores in its metadata (``bakecli:settings``), or {} when
    it has none or they do not parse."""
    raw = meta.get("bakecli:settings")
    if not raw:
        return {}
    try:
        data = json.loads(raw)
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}


@dataclass(frozen=True)
class Conventions:
    """The tangent-space conventions a map's metadata records; None where it records
    none (or a value bakecli does not know).

    y_down : green points down (DirectX). bitangent : one of `settings.BITANGENT_MODES`.
    tangent_basis : one of `settings.TANGENT_BASES`.
    """

    y_down: bool | None = None
    bitangent: str | None = None
    tangent_basis: str | None = None


def recorded_conventions(meta: dict[str, str], settings: dict[str, Any]) -> Conventions:
    """What the metadata `meta` (with its parsed bake `settings`) records about the
    tangent-space conventions: each ``bakecli:`` attribute first (``convention``,
    ``bitangent``, ``tangent_basis``), else the bake setting of the same meaning
    (``y_down``, ``bitangent``, ``tangent_basis``)."""
    tag = meta.get("bakecli:convention")
    if tag in (CONVENTION_TAGS[False], CONVENTION_TAGS[True]):
        y_down: bool | None = tag == CONVENTION_TAGS[True]
    else:
        y_down = settings.get("y_down") if isinstance(settings.get("y_down"), bool) else None
    bitangent = meta.get("bakecli:bitangent", settings.get("bitangent"))
    basis = meta.get("bakecli:tangent_basis", settings.get("tangent_basis"))
    return Conventions(y_down, bitangent if bitangent in BITANGENT_MODES else None,
                       basis if basis in TANGENT_BASES else None)


def conventions_metadata(y_down: bool, bitangent: str | None = None,
                         tangent_basis: str | None = None) -> dict[str, str]:
    """The ``bakecli:`` attributes (keys without the prefix) that record a tangent-space
    map's conventions, as `recorded_conventions` reads them; None leaves one out."""
    extra = {"convention": CONVENTION_TAGS[bool(y_down)]}
    if bitangent is not None:
        extra["bitangent"] = bitangent
    if tangent_basis is not None:
        extra["tangent_basis"] = tangent_basis
    return extra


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


@dataclass
class MapFile:
    """A map file decoded into what it means.

    values : (H, W, 3) float32 normal vectors (not renormalised, the file's green
        direction), (H, W) float32 heights: object units, or codes in [0, 1] for an
        8/16-bit map without ``bakecli:height_range`` (`units` "normalised"), (H, W)
        float32 values in [0, 1] of a "unit" map (`units` the kind's), (H, W[, C])
        float32 quantities of a "scaled" map (`units` its ``bakecli:value_unit``), or
        (H, W, 3) float32 linear RGB of a "color" map (`units` its stored colour space).
    kind : the codec family the map decodes as (`maps.codecs`): "normal", "height",
        "unit", "scaled" or "color".
    map_name : ``bakecli:map`` ("normal-tangent", "normal-object", "height", ...), or "".
    meta : every attribute of the file, as strings; `settings` the parsed bake settings.
    is_float : float pixels (EXR); `bits` the integer bit depth (8, 16), 0 for float.
    encoding : "encoded" or "raw" for normal maps (see `normal_encoding`), None for heights.
    units : heights' units, "object" or "normalised" (a unit map's: its kind's
        `MapKind.units`, else "unit interval"); `height_range` the [lo, hi] an
        8/16-bit map's codes 0 and 1 were mapped to (its ``bakecli:height_range``, or the
        range `read_map` was given for a map without one).
    space : "tangent" or "object" (normal maps; "tangent" when the metadata does not say).
    recorded : the tangent-space conventions the metadata records (`recorded_conventions`);
        `y_down`, `bitangent` and `tangent_basis` are those, or OpenGL, per-pixel and
        "mikktspace" where it records none.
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
    recorded: Conventions = field(default_factory=Conventions)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in texels."""
        return int(self.values.shape[1]), int(self.values.shape[0])

    def backgrounds(self) -> list[np.ndarray]:
        """The values a texel no UV triangle covers decodes to in this file (`BACKGROUNDS`
        after the file's quantisation): one per map this file can be, (3,) or () float32
        each (a normal map without ``bakecli:map`` may be either space)."""
        if self.kind == "color":
            return [self.stored(np.float32(kind_of(self.map_name).background))]
        if self.kind == "scaled":
            kind = kind_of(self.map_name)
            bg = kind.background if kind else (0.0,) * self.channels
            return [self.stored_scaled(np.asarray(bg, np.float64))]
        if self.kind != "normal":
            kind = kind_of(self.map_name)
            return [self.stored(kind.background[0] if kind else 0.0)]
        names = [self.map_name] if self.map_name in BACKGROUNDS else list(
            NORMAL_MAP_OF_SPACE.values())
        return [self.stored(np.float32(BACKGROUNDS[n])) for n in names]

    def foreground(self) -> np.ndarray:
        """(H, W) bool: texels whose value is none of the `backgrounds`."""
        fg = np.ones(self.values.shape[:2], bool)
        for bg in self.backgrounds():
            same = self.values == bg
            fg &= ~(same.all(axis=-1) if self.values.ndim == 3 else same)
        return fg

    @property
    def channels(self) -> int:
        """Decoded values per texel (3 for a normal map, 1 for a height)."""
        return 1 if self.values.ndim == 2 else int(self.values.shape[2])

    def decode_terms(self) -> list[DecodeTerm]:
        """Per decoded channel, how the file's stored number (float, or integer code)
        decodes: ``value = stored * scale + offset`` (`maps.codecs.Codec.decode_terms`,
        from the file's metadata)."""
        return _decode_terms(self.kind, self.meta, self.is_float, self.bits,
                             self.channels, self.map_name, self.path)

    def stored_scaled(self, value: np.ndarray) -> np.ndarray:
        """A scaled map's value in stored units ([0, 1], one per channel) as this file
        stores it (PNG codes: clamped and rounded) and decodes it."""
        v = np.asarray(value, np.float64)
        if not self.is_float:
            v = quantize(v, self.bits).astype(np.float64)
        else:
            v = v.astype(np.float32).astype(np.float64)
        terms = self.decode_terms()
        out = np.array([v[c] * t.scale + t.offset for c, t in enumerate(terms)], np.float32)
        return out[0] if len(out) == 1 else out

    def stored(self, value: np.ndarray | float) -> np.ndarray:
        """`value` (a vector, a height or a unit value) as this file would store and
        decode it: the bake's background after the file's quantisation, for instance."""
        if self.kind == "color":  # the kind's background after this file's encoding
            kind = kind_of(self.map_name)
            px = kind.codec.encode(np.asarray(value, np.float32)[None, None],
                                   "exr" if self.is_float else "png", self.bits or 32)[0]
            return decode_color(px, self.is_float, self.meta.get("bakecli:colorspace"))[0, 0]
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


def read_map(path: str | os.PathLike, kind: str | None = None, *,
             height_range: tuple[float, float] | None = None,
             work_per_texel: int = 0) -> MapFile:
    """Read a map and decode it by its metadata (see the module docstring).

    kind : "normal", "height" or "unit" to insist on one (an `InputError` for another),
        None to take it from ``bakecli:map`` (its kind's codec family), else from the
        channel count (3 or 4: normal, 1: height).
    height_range : [lo, hi] object units the codes 0 and 1 of an 8/16-bit height map
        without ``bakecli:height_range`` stand for (checked as --height-range); without
        it such a map reads as codes in [0, 1] (`units` "normalised"). The file's own
        range wins.
    work_per_texel : bytes a texel the caller needs beyond the decoded map (a comparison's
        differences, a derived map), counted with the decoding's own
        (`imagefile.DECODE_BYTES_PER_TEXEL`) when the header's size is checked against
        the memory this process may use, before a pixel is decoded: a map that would not
        fit is refused (`imagefile.check_decode_memory`).

    Raises `InputError` naming the file when it is missing, unreadable, too large for the
    memory, of the wrong kind, or carries metadata that contradicts its pixels.
    """
    try:
        pixels, meta, is_float = read_image(
            path, work_per_texel=DECODE_BYTES_PER_TEXEL + work_per_texel)
        return decode_map(path, pixels, meta, is_float, kind, height_range=height_range)
    except MemoryError:  # the estimate fell short: still one line naming the file
        raise InputError("out of memory decoding the map (more than this machine or "
                         "its ulimit -v allows)", path) from None


def decode_map(path: str | os.PathLike, pixels: np.ndarray, meta: dict[str, str],
               is_float: bool, kind: str | None = None, *,
               height_range: tuple[float, float] | None = None) -> MapFile:
    """`read_map` of pixels already read (`imagefile.read_image`'s (pixels, meta,
    is_float) of the file at `path`), so a caller that needs the stored pixels too (info)
    decodes the file once."""
    map_name = meta.get("bakecli:map", "")
    channels = pixels.shape[-1]
    map_kind = kind_of(map_name)
    if map_kind is not None:
        found = map_kind.codec.family
    elif map_name:
        raise InputError(f"a {map_name!r} map is not a map kind bakecli reads (one of "
                         f"{', '.join(KINDS)})", path)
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
        recorded = recorded_conventions(meta, settings)
        return MapFile(
            decode_normals(pixels, is_float, encoding), "normal", map_name, meta, str(path),
            is_float, bits, encoding=encoding,
            space=map_kind.space if map_kind and map_kind.space else "tangent",
            y_down=bool(recorded.y_down), bitangent=recorded.bitangent or "per-pixel",
            tangent_basis=recorded.tangent_basis or "mikktspace", settings=settings,
            recorded=recorded)
    if found == "color":
        if channels < 3:
            raise InputError(f"a colour map needs 3 channels, this one has {channels}", path)
        return MapFile(decode_color(pixels, is_float, meta.get("bakecli:colorspace")),
                       "color", map_name, meta, str(path), is_float, bits,
                       units=meta.get("bakecli:colorspace", "sRGB" if not is_float
                                      else "linear") + " (decoded to linear RGB)",
                       settings=settings)
    if found == "scaled":
        c = map_kind.channels if map_kind else channels
        if channels < c:
            raise InputError(f"a {map_name} map needs {c} channels, this one has "
                             f"{channels}", path)
        terms = _decode_terms("scaled", meta, is_float, bits, c, map_name, path)
        values = np.empty(pixels.shape[:2] + ((c,) if c > 1 else ()), np.float32)
        flat = values.reshape(pixels.shape[0], pixels.shape[1], c)
        for i, t in enumerate(terms):  # one float64 channel at a time
            flat[..., i] = pixels[..., i].astype(np.float64) * t.scale + t.offset
        return MapFile(values, "scaled", map_name, meta, str(path), is_float, bits,
                       units=terms[0].unit, settings=settings)
    plane = pixels[..., 0]
    if found == "unit":
        return MapFile(decode_unit(plane, is_float), "unit", map_name, meta, str(path),
                       is_float, bits, units=(map_kind.units if map_kind and map_kind.units
                                              else "unit interval"), settings=settings)
    units = "object"
    if is_float:
        height = plane.astype(np.float32)
        height_range = None
    else:
        height = plane.astype(np.float64) / float((1 << bits) - 1)
        units = "normalised"
        if "bakecli:height_range" in meta:
            height_range = _height_range(meta, path)
        elif height_range is not None:
            height_range = check_height_range(*height_range)
        if height_range is not None:
            lo, hi = height_range
            height = lo + height * (hi - lo)
            units = "object"
        height = height.astype(np.float32)
    return MapFile(height, "height", map_name, meta, str(path), is_float, bits,
                   units=units, height_range=height_range, settings=settings)


def _decode_terms(family: str, meta: dict[str, str], is_float: bool, bits: int,
                  channels: int, map_name: str, path: str | os.PathLike
                  ) -> list[DecodeTerm]:
    """`Codec.decode_terms` of the `family`'s codec for a file, its `InputError`s naming
    `path`; a unit map's unit is its kind's."""
    kind = kind_of(map_name)
    try:
        return Codec(family).decode_terms(meta, is_float, bits, channels,
                                          kind.units if kind else None)
    except InputError as exc:
        raise InputError(str(exc), path) from None


def _height_range(meta: dict[str, str], path: str | os.PathLike) -> tuple[float, float]:
    """[lo, hi] object units that PNG codes 0 and 1 stand for (``bakecli:height_range``),
    checked as --height-range is (`settings.check_height_range`)."""
    raw = meta["bakecli:height_range"]
    try:
        lo, hi = (float(x) for x in json.loads(raw))
    except (ValueError, TypeError):
        raise InputError(f"bakecli:height_range {raw!r} is not [lo, hi]", path) from None
    try:
        return check_height_range(lo, hi, "bakecli:height_range")
    except InputError as exc:
        raise InputError(str(exc), path) from None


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
    kind = kind_of(map_name)
    if kind is None:  # a --debug-rays map: its pixels are stored as given
        pixels = np.asarray(data)
    else:
        pixels, added = kind.codec.encode(data, fmt, bit_depth,
                                          normal_encoding=normal_encoding,
                                          height_range=height_range)
        extra.update(added)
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

    map_name : a map kind's name (`maps.KINDS`: "normal-tangent", "height", ...); any
        other name (the --debug-rays maps "rays" and "ray-length") stores `data` as
        given, in its dtype.
    data : (H, W, 3) unit vectors, (H, W) heights in object units, or (H, W) values in
        [0, 1] (a unit map such as opacity): what the kind's codec encodes.
    fmt, bit_depth, compression : "exr" (16/32, `compression` its codec) or "png" (8/16).
    settings_json : the bake settings, stored as ``bakecli:settings``.
    extra : more ``bakecli:`` attributes (see `bake_metadata`).
    normal_encoding : "encoded" or "raw" (EXR only); recorded as
        ``bakecli:normal_encoding`` on every normal map.
    height_range : [lo, hi] object units a PNG height map's codes 0 and 1 stand for
        (required for a PNG height map); recorded as ``bakecli:height_range``.
    """
    pixels, meta = encode_map(map_name, data, fmt=fmt, bit_depth=bit_depth,
                              settings_json=settings_json, extra=extra,
                              normal_encoding=normal_encoding, height_range=height_range)
    return write_image(path, pixels, meta, compression=compression)
