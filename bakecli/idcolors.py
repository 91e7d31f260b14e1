"""idcolors.py: the id map's colours: one per high-poly part, material or vertex colour.

A name's colour is derived from the name alone, so it is the same in every bake, file,
machine and version: the SHA-256 of the name's UTF-8 bytes (names that are not UTF-8,
from a file system, by their surrogate escapes) gives a hue uniform over the circle
(its first 4 bytes), a saturation in [0.55, 1] and a value in [0.70, 1] (its next two),
converted from HSV to an 8-bit sRGB code per channel (`name_color`). Saturated and
bright colours are far from black (the map's background) and from each other in hue; a
texture artist picks a part by clicking its colour (Substance's colour selection, a
mask by ID). The name -> colour table is recorded in the map (``bakecli:id_table``).

Hashed hues can land close for two names of one asset: `close_pairs` finds the pairs
within `CLOSE_CODES` of each other on every channel, and the bake warns naming them
(renaming one part changes its colour and nothing else's).

With ``--id-from vertex-color`` the colour is the high-poly's own: each face takes the
colour most of its corners share (8-bit sRGB codes; corner 0's where all three differ),
so a face holds one id and an id border follows the faces' edges, as with names.
"""

from __future__ import annotations

import colorsys
import hashlib
import logging
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .mesh.meshio import MeshArrays

log = logging.getLogger("bakecli")

#: Two ids whose colours differ by at most this many 8-bit codes on every channel are
#: reported as hard to tell apart.
CLOSE_CODES = 24
#: The most table entries recorded in a map (an id map from vertex colours of a scan
#: can hold thousands of colours; the count is recorded beside them).
MAX_TABLE = 4096


def name_color(name: str) -> tuple[int, int, int]:
    """The 8-bit sRGB code (r, g, b) of an id named `name` (module docstring)."""
    digest = hashlib.sha256(name.encode("utf-8", "surrogateescape")).digest()
    hue = int.from_bytes(digest[:4], "big") / 2**32
    sat = 0.55 + 0.45 * digest[4] / 255
    val = 0.70 + 0.30 * digest[5] / 255
    r, g, b = colorsys.hsv_to_rgb(hue, sat, val)
    return round(r * 255), round(g * 255), round(b * 255)


def hex_code(rgb) -> str:
    """(r, g, b) 8-bit codes as "#rrggbb"."""
    return "#{:02x}{:02x}{:02x}".format(*(int(c) for c in rgb))


@dataclass(frozen=True)
class IdColors:
    """The id of every high-poly face, as colours.

    face_codes : (F, 3) uint8 sRGB codes of each face's id colour.
    table : id name -> "#rrggbb", in the order the ids appear (parts, materials, or the
        distinct vertex colours themselves); at most `MAX_TABLE` entries.
    count : how many ids there are (the table may hold fewer).
    """

    face_codes: np.ndarray
    table: dict[str, str]
    count: int


def id_colors(high: MeshArrays, source: str) -> IdColors:
    """The ids of `high`'s faces by `source` ("name", "material", "vertex-color";
    `settings.ID_SOURCES`). `InputError` naming the high-poly for vertex colours it does
    not have."""
    if source == "vertex-color":
        return _vertex_color_ids(high)
    names, index = ((high.part_names, high.face_part) if source == "name"
                    else (high.material_names, high.face_material))
    used = np.unique(index)
    codes = np.array([name_color(n) for n in names], np.uint8).reshape(-1, 3)
    table = {names[i]: hex_code(codes[i]) for i in used[:MAX_TABLE]}
    for a, b in close_pairs({names[i]: codes[i] for i in used}):
        log.warning("id colours of %r and %r differ by at most %d codes a channel (%s, "
                    "%s): hard to tell apart; renaming one changes its colour", a, b,
                    CLOSE_CODES, table.get(a, ""), table.get(b, ""))
    return IdColors(codes[index], table, len(used))


def _vertex_color_ids(high: MeshArrays) -> IdColors:
    if high.colors is None:
        raise InputError("high-poly has no vertex colours: --id-from vertex-color needs "
                         "them (PLY red/green/blue, OBJ v x y z r g b, glTF COLOR_0)",
                         high.path or None)
    from .maps.codecs import linear_to_srgb

    rgb = high.colors[:, :3]
    if high.color_space == "linear":
        rgb = linear_to_srgb(rgb)
    codes = np.rint(np.clip(rgb, 0.0, 1.0) * 255).astype(np.uint8)[high.faces]  # (F,3,3)
    same01 = (codes[:, 0] == codes[:, 1]).all(axis=1)
    same12 = (codes[:, 1] == codes[:, 2]).all(axis=1)
    face = np.where((same12 & ~same01)[:, None], codes[:, 1], codes[:, 0])
    distinct, counts = np.unique(face, axis=0, return_counts=True)
    order = np.argsort(-counts, kind="stable")[:MAX_TABLE]
    table = {hex_code(distinct[i]): hex_code(distinct[i]) for i in order}
    return IdColors(np.ascontiguousarray(face), table, len(distinct))


def close_pairs(colors: dict[str, np.ndarray]) -> list[tuple[str, str]]:
    """Pairs of names whose (3,) colour codes differ by at most `CLOSE_CODES` on every
    channel (each pair once, in the dict's order). Quadratic in the names: parts and
    materials number hundreds at most; beyond 2000 none is checked."""
    names = list(colors)
    if len(names) > 2000 or len(names) < 2:
        return []
    c = np.array([colors[n] for n in names], np.int32)
    diff = np.abs(c[:, None, :] - c[None, :, :]).max(axis=2)
    i, j = np.nonzero(np.triu(diff <= CLOSE_CODES, k=1))
    return [(names[a], names[b]) for a, b in zip(i, j, strict=True)]
