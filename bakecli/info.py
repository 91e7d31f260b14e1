"""info.py: what `bakecli info` shows of one map file (`describe_map`).

The file's own terms (size, file format, channels, stored type, its attributes) come from
its header (`imagefile.read_header`), read before a pixel is decoded; the stored values'
ranges per channel from its pixels (`imagefile.decode_image`); what the values mean from
`mapfile.decode_map` of those pixels (the file is decoded once): the kind, the normal
encoding, the decoded ranges and how a script decodes each channel (``decode``: per
channel ``scale``, ``offset`` and ``unit``, so ``value = stored * scale + offset`` with
stored the file's float or integer code: `mapfile.MapFile.decode_terms`). An image that
is not a map (a heat map, a foreign picture) is described without them. The
``bakecli:*`` metadata is shown with every value that is JSON parsed.

An image whose pixels would not fit in the memory this process may use (a small file
that declares a huge image) is described from its header alone: no ranges, and
``values_not_read`` says why (a warning on stderr too). Ranges are over the finite
values (None for a channel that holds none); NaN and infinite values are counted in
``nonfinite``, a key present only when the file holds some.
"""

from __future__ import annotations

import json
import logging
import math
import os
from typing import Any

import numpy as np

from .errors import InputError

log = logging.getLogger("bakecli")


def finite_or_null(doc: Any) -> Any:
    """`doc` with every float that is not finite (NaN, inf) replaced by None, so its JSON
    holds no bare NaN or Infinity token, which is not JSON (Python's json writes them):
    for the --json documents of check and info, whatever the data."""
    if isinstance(doc, float):
        return doc if math.isfinite(doc) else None
    if isinstance(doc, dict):
        return {k: finite_or_null(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [finite_or_null(v) for v in doc]
    return doc


def finite_range(values: np.ndarray) -> list[float | None]:
    """[min, max] of the finite values of `values`, [None, None] when none is finite."""
    finite = values[np.isfinite(values)] if values.dtype.kind == "f" else values
    if not finite.size:
        return [None, None]
    return [float(finite.min()), float(finite.max())]


def nonfinite_counts(values: np.ndarray) -> dict[str, int] | None:
    """{"texels", "nan", "inf"}: texels (rows of the last axis) with any NaN or infinite
    value, and the NaN and infinite values, or None when `values` holds none (or is
    integer)."""
    if values.dtype.kind != "f":
        return None
    nan = np.isnan(values)
    inf = np.isinf(values)
    n_nan, n_inf = int(nan.sum()), int(inf.sum())
    if not n_nan and not n_inf:
        return None
    bad = (nan | inf).reshape(-1, values.shape[-1]).any(axis=1)
    return {"texels": int(bad.sum()), "nan": n_nan, "inf": n_inf}


def describe_map(path: str | os.PathLike) -> dict[str, Any]:
    """What `bakecli info` shows: size, file format, channels, stored type, per-channel
    value ranges (stored and decoded), non-finite counts, and the bake metadata
    (settings parsed)."""
    from .imagefile import DECODE_BYTES_PER_TEXEL, check_decode_memory, decode_image, read_header
    from .mapfile import decode_map

    header = read_header(path)
    names = list(header.channel_names) if any(header.channel_names) else []
    c = header.channels
    info: dict[str, Any] = {
        "path": str(path),
        "size": [header.width, header.height],
        "format": header.format_name,
        "channels": names or [str(i) for i in range(c)],
        "dtype": header.stored,
        "ranges": {},
    }
    meta = header.meta
    bake_meta: dict[str, Any] = {}
    for key in sorted(meta):
        if not key.startswith("bakecli:"):
            continue
        raw = meta[key]
        try:
            value = json.loads(raw)
        except ValueError:
            value = raw
        bake_meta[key.split(":", 1)[1]] = value
    info["bakecli"] = bake_meta
    others = {k: meta[k] for k in sorted(meta) if not k.startswith(("bakecli:", "oiio:"))}
    info["attributes"] = others
    try:
        # the stored pixels and the decoded map are held at once
        check_decode_memory(header, 2 * DECODE_BYTES_PER_TEXEL)
    except InputError as exc:
        info["values_not_read"] = str(exc).removeprefix(f"{header.path}: ")
        log.warning("%s; its values were not read", exc)
        return info
    try:
        pixels, meta, is_float = decode_image(header)
        flat = pixels.reshape(-1, c)
        info["ranges"] = {n: finite_range(flat[:, i])
                          for i, n in enumerate(names or range(c))} if flat.size else {}
        bad = nonfinite_counts(flat)
        if bad:
            info["nonfinite"] = bad
        try:
            decoded = decode_map(path, pixels, meta, is_float)
        except InputError:
            decoded = None
        del pixels, flat
    except MemoryError:  # the estimate fell short: still one line naming the file
        raise InputError("out of memory reading the image's values", path) from None
    if decoded is not None:
        if decoded.kind == "height" and decoded.units != "object":
            log.warning("%s: no bakecli:height_range metadata; heights read as codes in "
                        "[0, 1]", path)
        v = decoded.values.reshape(-1, decoded.channels)
        info["kind"] = decoded.kind
        if decoded.kind == "normal":
            info["normal_encoding"] = decoded.encoding
            info["decoded_ranges"] = {a: finite_range(v[:, i]) for i, a in enumerate("xyz")}
        elif decoded.kind == "color":  # linear RGB
            info["colorspace"] = meta.get("bakecli:colorspace", "")
            info["decoded_ranges"] = {a: finite_range(v[:, i]) for i, a in enumerate("rgb")}
        elif decoded.channels > 1:  # a scaled vector (position: object units)
            info["decoded_ranges"] = {a: finite_range(v[:, i]) for i, a in enumerate("xyz")}
        else:
            # one channel: a height (object units), a unit map's value in [0, 1] or a
            # scaled map's quantity
            label = "height" if decoded.kind == "height" else "value"
            info["decoded_ranges"] = {label: finite_range(v)}
        info["decode"] = decode_entry(decoded, info["channels"])
    return info


def decode_entry(decoded: Any, channel_names: list[str]) -> dict[str, Any]:
    """``info --json``'s ``decode``: how a script turns each stored channel of the map
    `decoded` (a `mapfile.MapFile`) into its value, ``value = stored * scale + offset``:
    {"stored": "float" or "uint8 code"/"uint16 code" (what `stored` is), "formula",
    "channels": {channel name: {"scale", "offset", "unit"}}}, the channels the map
    decodes (a normal map's first three)."""
    terms = decoded.decode_terms()
    return {"stored": "float" if decoded.is_float else f"uint{decoded.bits} code",
            "formula": "value = stored * scale + offset",
            "channels": {name: t.as_dict() for name, t in zip(channel_names, terms,
                                                                  strict=False)}}


def describe_map_set(pattern: str | os.PathLike) -> dict[str, Any]:
    """What `bakecli info` shows of a UDIM set (a path holding ``<UDIM>``): each tile's
    `describe_map`, the tiles its maps' ``bakecli:udim`` record as the set and those of
    them with no file (`missing`), and the distinct PNG height ranges of its tiles (one
    for a set baked together: the range is the whole asset's)."""
    from .udim import expand_tile_set

    tiles = {n: describe_map(p) for n, p in expand_tile_set(pattern).items()}
    recorded: set[int] = set()
    for info in tiles.values():
        udim = info["bakecli"].get("udim")
        if isinstance(udim, dict) and isinstance(udim.get("tiles"), list):
            recorded.update(int(n) for n in udim["tiles"])
    ranges = []
    for info in tiles.values():
        hr = info["bakecli"].get("height_range")
        if hr is not None and hr not in ranges:
            ranges.append(hr)
    return {"path": str(pattern), "udim": {
        "tiles": {str(n): info for n, info in tiles.items()},
        "recorded": sorted(recorded) if recorded else None,
        "missing": sorted(recorded - set(tiles)), "height_ranges": ranges}}
