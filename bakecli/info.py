"""info.py: what `bakecli info` shows of one map file (`describe_map`).

The file's own terms (size, file format, channels, stored type, the stored values'
ranges per channel, its attributes) come from the image itself (`imagefile.read_image`
and OpenImageIO's header); what the values mean comes from `mapfile.read_map`, through
`compare.load_map` (which warns of an 8/16-bit height map without a stored range): the
kind, the normal encoding and the decoded ranges. An image that is not a map (a heat
map, a foreign picture) is described without them. The ``bakecli:*`` metadata is shown
with every value that is JSON parsed.
"""

from __future__ import annotations

import json
import os
from typing import Any

from .errors import InputError


def describe_map(path: str | os.PathLike) -> dict[str, Any]:
    """What `bakecli info` shows: size, file format, channels, stored type, per-channel
    value ranges (stored and decoded), and the bake metadata (settings parsed)."""
    import OpenImageIO as oiio

    from .compare import load_map
    from .imagefile import read_image

    pixels, meta, is_float = read_image(path)
    inp = oiio.ImageInput.open(str(path))
    try:
        spec = inp.spec()
        file_format = inp.format_name()
        names = list(spec.channelnames)
        stored = str(spec.format)
    finally:
        inp.close()
    h, w, c = pixels.shape
    flat = pixels.reshape(-1, c)
    info: dict[str, Any] = {
        "path": str(path),
        "size": [w, h],
        "format": file_format,
        "channels": names or [str(i) for i in range(c)],
        "dtype": stored,
        "ranges": {n: [float(flat[:, i].min()), float(flat[:, i].max())]
                   for i, n in enumerate(names or range(c))} if flat.size else {},
    }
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
        decoded = load_map(path)
    except InputError:
        decoded = None
    if decoded is not None:
        v = decoded.values.reshape(-1, 3 if decoded.kind == "normal" else 1)
        info["kind"] = decoded.kind
        if decoded.kind == "normal":
            info["normal_encoding"] = decoded.encoding
            info["decoded_ranges"] = {a: [float(v[:, i].min()), float(v[:, i].max())]
                                      for i, a in enumerate("xyz")}
        else:
            # one channel: a height (object units) or a unit map's value in [0, 1]
            label = "height" if decoded.kind == "height" else "value"
            info["decoded_ranges"] = {label: [float(v.min()), float(v.max())]}
    return info
