"""udim.py: UDIM, a low-poly whose UVs span several texture tiles, one map file per tile.

A UDIM tile is the unit square [u0, u0 + 1] x [v0, v0 + 1] of UV space with u0 in 0..9
and v0 in 0..9, numbered 1001 + u0 + 10 v0 (1001 is [0, 1]^2, 1002 is right of it, 1011
above it); its maps are named with the number in place of the ``<UDIM>`` token that
Mari, Substance, Houdini, Blender and USD read: ``<low>_<map>.<tile>.<ext>``.

This module owns the tile logic of a bake and of the tools that read a tile set:

- `uv_tiles`: the tiles a bake makes (`UvTile`: number, UV offset, size, padding, faces),
  found from the low-poly's UVs, with the named failures (a face that straddles a tile
  border, UVs in a negative tile or beyond tile 9 in u or v); without --udim one tile,
  the whole layout wrapped into [0, 1] as before;
- `udim_hint`: the warning of a bake without --udim whose faces sit in whole tiles other
  than 1001;
- `tile_path`, `expand_tile_set`: file names with a tile number, and the files of a
  ``<UDIM>`` path.

Conventions: a face lies in the tile of its UV bounding box; a corner within
`BORDER_TOLERANCE` of a tile border counts as on it (a face that ends exactly at u = 1 is
in tile 1001). The maps of a tile are baked from its faces' UVs moved by the tile's
offset into [0, 1] (texel j of tile 1002 is u = 1 + (j + 0.5) / W), with the rays,
frames and tangents of the whole low-poly: MikkTSpace is computed from the UVs as given,
which is what an engine that reads the UDIM set computes; a tangent frame depends only on
UV differences, so it is the same with the offset removed (to float rounding).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import InputError
from .settings import UDIM_TILE_RANGE, BakeSettings

if TYPE_CHECKING:
    import numpy as np

    from .mesh.meshio import MeshArrays

#: The first tile, [0, 1]^2, and the last a bake takes (u0 and v0 in 0..9; the numbers
#: are settings.py's, which checks --udim-tiles and --udim-size with them); tile (u0, v0)
#: is FIRST_TILE + u0 + TILES_PER_ROW * v0.
FIRST_TILE, LAST_TILE = UDIM_TILE_RANGE
TILES_PER_ROW = 10
#: UV distance from a tile border within which a corner counts as on the border
#: (float32 UVs near 10 are 1e-6 apart).
BORDER_TOLERANCE = 1e-5
#: The token a UDIM path holds where the tile number goes (Mari, USD, Blender).
UDIM_TOKEN = "<UDIM>"


def tile_number(u0: int, v0: int) -> int:
    """The UDIM number of tile column `u0` (0..9) and row `v0`."""
    return FIRST_TILE + u0 + TILES_PER_ROW * v0


def tile_offset(number: int) -> tuple[int, int]:
    """(u0, v0): the UV corner of tile `number` (1002 -> (1, 0), 1011 -> (0, 1))."""
    k = number - FIRST_TILE
    return k % TILES_PER_ROW, k // TILES_PER_ROW


@dataclass(frozen=True)
class UvTile:
    """One map set of a bake.

    number : the UDIM number, or None for a bake without --udim (the whole layout,
        wrapped into [0, 1]). offset : (u0, v0), subtracted from the UVs of its faces.
    size : (width, height) texels. padding : texels. faces : (n,) int64 face indices
        of the low-poly baked into it (all faces without --udim).
    """

    number: int | None
    offset: tuple[int, int]
    size: tuple[int, int]
    padding: int
    faces: np.ndarray

    @property
    def wraps(self) -> bool:
        """Without --udim UVs outside [0, 1] wrap into the map; a UDIM tile's faces are
        clipped at its borders instead (a straddling face's other part is the other
        tile's)."""
        return self.number is None


def face_tile_spans(face_uvs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, 3, 2) per-corner UVs -> (lo, hi, valid): the (F, 2) int64 tile columns and
    rows of each face's UV bounding box, lowest and highest (`BORDER_TOLERANCE` at the
    borders), and (F,) bool, the faces that own texels (finite UVs, UV area > 0)."""
    import numpy as np

    e1 = face_uvs[:, 1] - face_uvs[:, 0]
    e2 = face_uvs[:, 2] - face_uvs[:, 0]
    with np.errstate(invalid="ignore", over="ignore"):
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        valid = np.isfinite(face_uvs).all(axis=(1, 2)) & (area > 1e-14)
    uv = np.where(valid[:, None, None], face_uvs, 0.5)
    lo = np.floor(uv.min(axis=1) + BORDER_TOLERANCE).astype(np.int64)
    hi = np.ceil(uv.max(axis=1) - BORDER_TOLERANCE).astype(np.int64) - 1
    return lo, np.maximum(hi, lo), valid


def uv_tiles(low: MeshArrays, settings: BakeSettings) -> list[UvTile]:
    """The map sets a bake of `low` makes: one (number None) without --udim; with it,
    every tile holding faces (or those --udim-tiles names), in number order, each with
    its size (--udim-size, else --size) and padding (--padding, else the default for
    its size). Raises `InputError` naming the low-poly file and the face for a face that
    straddles a border (unless --udim-straddle split), UVs in a negative tile, beyond
    u or v tile 9, or an --udim-tiles tile that holds no face."""
    import numpy as np

    from .settings import default_padding

    if not settings.udim:
        return [UvTile(None, (0, 0), settings.size, settings.padding_texels,
                       np.arange(len(low.faces), dtype=np.int64))]
    where = low.path or None
    lo, hi, valid = face_tile_spans(low.uvs[low.faces])
    _refuse_unnumbered(low, lo, hi, valid, where)
    straddles = valid & (lo != hi).any(axis=1)
    if straddles.any() and settings.udim_straddle == "error":
        _refuse_straddling(low, lo, hi, straddles, where)
    holding = _tiles_of_faces(lo, hi, valid)
    numbers = sorted(holding)
    if settings.udim_tiles is not None:
        missing = [n for n in settings.udim_tiles if n not in holding]
        if missing:
            raise InputError(f"--udim-tiles {missing[0]}: no face of the low-poly lies in "
                             f"that tile (its tiles: {_listed(numbers)})", where)
        if len(settings.udim_tiles) < len(holding):
            _warn_partial_range(low, settings)
        numbers = list(settings.udim_tiles)
    sizes = dict(settings.udim_size)
    unused = sorted(set(sizes) - set(holding))
    if unused:
        import logging

        logging.getLogger("bakecli").warning(
            "%s: --udim-size names tile %s, which holds no face of the low-poly (its "
            "tiles: %s); ignored", low.path or "low-poly", _listed(unused), _listed(numbers))
    tiles = []
    for n in numbers:
        size = sizes.get(n, settings.size)
        padding = settings.padding if settings.padding is not None else default_padding(size)
        tiles.append(UvTile(n, tile_offset(n), size, int(padding),
                            np.asarray(holding[n], dtype=np.int64)))
    return tiles


def _warn_partial_range(low: MeshArrays, settings: BakeSettings) -> None:
    """Some tiles baked with a range chosen from the data (a PNG height map without
    --height-range): the range is those tiles', which a tile rebaked into an existing set
    must not have; say so, and what to give."""
    import logging

    from .maps import KINDS

    if any(KINDS[n].codec.needs_whole_map(settings.format, settings.height_range)
           for n in settings.maps):
        logging.getLogger("bakecli").warning(
            "%s: --udim-tiles bakes some of the tiles, and the PNG height range is chosen "
            "over those alone; to rebake tiles into an existing set give its range, "
            "--height-range LO,HI (bakecli info shows it)", low.path or "low-poly")


def _tiles_of_faces(lo: np.ndarray, hi: np.ndarray, valid: np.ndarray
                    ) -> dict[int, np.ndarray]:
    """Tile number -> the faces with texels in it (a straddling face in each it spans)."""
    import numpy as np

    out: dict[int, list[np.ndarray]] = {}
    faces = np.nonzero(valid)[0]
    inside = faces[(lo[faces] == hi[faces]).all(axis=1)]
    keys = tile_number(lo[inside, 0], lo[inside, 1])
    for n in np.unique(keys):
        out.setdefault(int(n), []).append(inside[keys == n])
    for f in faces[(lo[faces] != hi[faces]).any(axis=1)]:  # few: straddling faces
        for u0 in range(lo[f, 0], hi[f, 0] + 1):
            for v0 in range(lo[f, 1], hi[f, 1] + 1):
                out.setdefault(tile_number(u0, v0), []).append(np.array([f]))
    return {n: np.sort(np.concatenate(parts)) for n, parts in sorted(out.items())}


def _refuse_unnumbered(low: MeshArrays, lo: np.ndarray, hi: np.ndarray,
                       valid: np.ndarray, where: str | None) -> None:
    """`InputError` for the first face (in face order) with UVs in a negative tile or in
    u or v tile 10 or beyond: no UDIM number names them."""
    import numpy as np

    negative = valid & (lo < 0).any(axis=1)
    beyond = valid & (hi >= TILES_PER_ROW).any(axis=1)
    bad = np.nonzero(negative | beyond)[0]
    if not len(bad):
        return
    f = int(bad[0])
    uv = low.uvs[low.faces[f]]
    span = (f"u {uv[:, 0].min():.6g}..{uv[:, 0].max():.6g}, "
            f"v {uv[:, 1].min():.6g}..{uv[:, 1].max():.6g}")
    more = f" (and {len(bad) - 1} more faces)" if len(bad) > 1 else ""
    if negative[f]:
        reason = ("has UVs in a negative tile: UDIM tiles start at u = 0, v = 0 (tile "
                  f"{FIRST_TILE})")
    else:
        axis = "u" if hi[f, 0] >= TILES_PER_ROW else "v"
        reason = (f"has UVs in {axis} tile {int(hi[f, 0 if axis == 'u' else 1])}: UDIM "
                  f"numbers hold u and v tiles 0..9 (tiles {FIRST_TILE}..{LAST_TILE})")
    raise InputError(f"--udim: face {f} ({span}) {reason}{more}", where)


def _refuse_straddling(low: MeshArrays, lo: np.ndarray, hi: np.ndarray,
                       straddles: np.ndarray, where: str | None) -> None:
    """`InputError` naming the first face that straddles a tile border and its tiles."""
    import numpy as np

    bad = np.nonzero(straddles)[0]
    f = int(bad[0])
    tiles = [tile_number(u0, v0) for v0 in range(lo[f, 1], hi[f, 1] + 1)
             for u0 in range(lo[f, 0], hi[f, 0] + 1)]
    uv = low.uvs[low.faces[f]]
    more = f"; {len(bad) - 1} more faces straddle a border" if len(bad) > 1 else ""
    raise InputError(
        f"--udim: face {f} straddles UDIM tiles {_listed(tiles)} (u "
        f"{uv[:, 0].min():.6g}..{uv[:, 0].max():.6g}, v {uv[:, 1].min():.6g}.."
        f"{uv[:, 1].max():.6g}){more}; move it into one tile, or --udim-straddle split "
        "bakes each part into the tile it lies in", where)


def udim_hint(face_uvs: np.ndarray) -> list[int] | None:
    """For a bake without --udim: the tiles, when every face that owns texels sits in
    one whole tile with a UDIM number and some tile is not 1001 (a UDIM layout that
    would wrap into one map); else None."""
    lo, hi, valid = face_tile_spans(face_uvs)
    if not valid.any():
        return None
    lo, hi = lo[valid], hi[valid]
    if (lo != hi).any() or (lo < 0).any() or (hi >= TILES_PER_ROW).any():
        return None
    import numpy as np

    tiles = sorted(int(n) for n in np.unique(tile_number(lo[:, 0], lo[:, 1])))
    return tiles if tiles != [FIRST_TILE] else None


def _listed(numbers: list[int]) -> str:
    return ", ".join(str(n) for n in numbers)


def tile_path(path: Path, number: int | None) -> Path:
    """``name.ext`` -> ``name.<number>.ext`` (unchanged for number None)."""
    if number is None:
        return path
    return path.with_name(f"{path.stem}.{number}{path.suffix}")


_TILE_FILE = re.compile(r"^(?P<head>.*)\.(?P<tile>1\d\d\d)(?P<tail>\.[^.]+)$")


def udim_pattern(path: str | Path) -> str | None:
    """The ``<UDIM>`` pattern of a map path: a path with the token as given, else one
    whose name ends ``.<tile>.<ext>`` with a UDIM number (``crate_height.1002.png`` ->
    ``crate_height.<UDIM>.png``); None for a plain map."""
    text = str(path)
    if UDIM_TOKEN in Path(text).name:
        return text
    m = _TILE_FILE.match(Path(text).name)
    if m is None or not FIRST_TILE <= int(m["tile"]) <= LAST_TILE:
        return None
    return str(Path(text).with_name(f"{m['head']}.{UDIM_TOKEN}{m['tail']}"))


def map_set(path: str | Path) -> dict[int | None, Path]:
    """The maps a tool is given as one argument: a ``<UDIM>`` path -> its tiles' files
    (`expand_tile_set`), any other path -> {None: path} (one map)."""
    if UDIM_TOKEN in Path(str(path)).name:
        return dict(expand_tile_set(path))
    return {None: Path(path)}


def tile_outputs(source: str | Path, out: str | Path
                 ) -> list[tuple[int | None, Path, Path]]:
    """(tile, input, output) of each map a command that makes one map of another
    (convert, height2normal) makes: `source` itself, or with <UDIM> in `source` (and
    then in `out` too) every tile of the set. `InputError` when only one holds it."""
    out = Path(out)
    if UDIM_TOKEN not in str(source):
        if UDIM_TOKEN in out.name:
            raise InputError(f"-o holds {UDIM_TOKEN} and the input does not (a UDIM set "
                             f"has {UDIM_TOKEN} in both)", out)
        return [(None, Path(source), out)]
    if UDIM_TOKEN not in out.name:
        raise InputError(f"the input is a UDIM set: -o must hold {UDIM_TOKEN} too (one file "
                         "per tile)", out)
    return [(n, src, out.with_name(out.name.replace(UDIM_TOKEN, str(n))))
            for n, src in expand_tile_set(source).items()]


def same_tiles(a: dict, b: dict, what_a: str, what_b: str, where: str | Path) -> list:
    """The tile numbers of two map sets (`map_set`), which must be the same: an
    `InputError` naming `where` and the first tile one has and the other lacks."""
    for n in a:
        if n not in b:
            raise InputError(f"tile {n} of {what_a} has no tile in {what_b} (its tiles: "
                             f"{_listed([t for t in b if t is not None]) or 'none'})", where)
    for n in b:
        if n not in a:
            raise InputError(f"tile {n} of {what_b} has no tile in {what_a} (its tiles: "
                             f"{_listed([t for t in a if t is not None]) or 'none'})", where)
    return list(a)


class TileImages:
    """The decoded maps of a UDIM set, sampled as one texture over UV space, as an
    engine that reads the set samples it: a UV in tile (u0, v0) reads that tile's map at
    (u - u0, v - v0); a UV in a tile the set lacks reads `missing`.

    tiles : tile number -> (H, W) or (H, W, C) array (sizes may differ between tiles).
    """

    def __init__(self, tiles: dict[int, np.ndarray], missing: Any = 0.0) -> None:
        self.tiles = dict(tiles)
        self.missing = missing
        first = next(iter(self.tiles.values()))
        self.channel_shape = first.shape[2:]

    def sample(self, uv: np.ndarray, sampler, wrap: bool = True) -> np.ndarray:
        """`sampler(image, uv, wrap=False)` (`displace.sample_bilinear`) of each UV in its
        tile's map, (n,) or (n, C) float64. A tile's edge texels are clamped whatever
        `wrap` says: across a tile's border lies another tile's file, not its own other
        edge (the bake pads each tile, so its edge texels hold its islands' values)."""
        import numpy as np

        uv = np.asarray(uv, np.float64).reshape(-1, 2)
        out = np.full((len(uv),) + self.channel_shape, self.missing, np.float64)
        with np.errstate(invalid="ignore"):
            cell = np.floor(uv).astype(np.int64)
        number = tile_number(cell[:, 0], cell[:, 1])
        inside = (cell[:, 0] >= 0) & (cell[:, 0] < TILES_PER_ROW) & (cell[:, 1] >= 0)
        for n, image in self.tiles.items():
            sel = np.nonzero(inside & (number == n))[0]
            if len(sel):
                out[sel] = sampler(image, uv[sel] - cell[sel], wrap=False)
        return out

    def span(self) -> tuple[float, float]:
        """(lowest, highest) value of every tile's map."""
        return (min(float(a.min()) for a in self.tiles.values()),
                max(float(a.max()) for a in self.tiles.values()))


def with_neighbours(tiles: dict[int, np.ndarray], number: int, wrap: bool) -> np.ndarray:
    """Tile `number`'s (H, W) map with a border of one texel taken from its neighbours
    in the set (the tile above's bottom row, the right one's left column, the diagonal
    ones' corners; neighbours of another size are no neighbours), where the set has
    none repeated from its own edge, or with `wrap` its opposite edge: (H + 2, W + 2),
    for finite differences that run across tile borders as inside a tile."""
    import numpy as np

    h = tiles[number]
    p = np.pad(h, 1, mode="wrap" if wrap else "edge")
    u0, v0 = tile_offset(number)

    def neighbour(du: int, dv: int) -> np.ndarray | None:
        u, v = u0 + du, v0 + dv
        if not (0 <= u < TILES_PER_ROW and 0 <= v < TILES_PER_ROW):
            return None
        other = tiles.get(tile_number(u, v))
        return other if other is not None and other.shape == h.shape else None

    sides = {(0, 1): (np.s_[0, 1:-1], np.s_[-1, :]), (0, -1): (np.s_[-1, 1:-1], np.s_[0, :]),
             (-1, 0): (np.s_[1:-1, 0], np.s_[:, -1]), (1, 0): (np.s_[1:-1, -1], np.s_[:, 0]),
             (-1, 1): (np.s_[0, 0], np.s_[-1, -1]), (1, 1): (np.s_[0, -1], np.s_[-1, 0]),
             (-1, -1): (np.s_[-1, 0], np.s_[0, -1]), (1, -1): (np.s_[-1, -1], np.s_[0, 0])}
    for (du, dv), (dst, src) in sides.items():
        other = neighbour(du, dv)
        if other is not None:
            p[dst] = other[src]
    return p


def value_span(values: np.ndarray | TileImages) -> tuple[float, float]:
    """(lowest, highest) value of a map or of every map of a UDIM set."""
    if isinstance(values, TileImages):
        return values.span()
    return float(values.min()), float(values.max())


def expand_tile_set(pattern: str | Path) -> dict[int, Path]:
    """The files of a ``<UDIM>`` path: tile number -> path, in number order, for every
    file in its folder that matches it with a UDIM number. Raises `InputError` naming
    the pattern when none does."""
    text = str(pattern)
    name = Path(text).name
    if name.count(UDIM_TOKEN) != 1:
        raise InputError(f"a UDIM path holds {UDIM_TOKEN} once in its file name", text)
    folder = Path(text).parent
    head, tail = name.split(UDIM_TOKEN)
    rx = re.compile(re.escape(head) + r"(1\d\d\d)" + re.escape(tail) + r"$")
    found: dict[int, Path] = {}
    try:
        entries = sorted(p.name for p in (folder if str(folder) else Path(".")).iterdir())
    except OSError as exc:
        raise InputError(f"cannot list the folder of a UDIM path ({exc.strerror or exc})",
                         text) from None
    for entry in entries:
        m = rx.match(entry)
        if m and FIRST_TILE <= int(m[1]) <= LAST_TILE:
            found[int(m[1])] = folder / entry
    if not found:
        raise InputError(f"no file matches this UDIM path (tiles {FIRST_TILE}..{LAST_TILE} "
                         f"in place of {UDIM_TOKEN})", text)
    return dict(sorted(found.items()))
