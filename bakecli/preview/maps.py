"""maps.py: the decoded normal and height maps a preview applies, read through
`mapfile.read_map` and `heightmap.read_height_map`."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..settings import BakeSettings
from ..udim import UDIM_TOKEN


@dataclass
class PreviewMaps:
    """The decoded maps a preview applies.

    normal : (H, W, 3) float32 vectors (not renormalised), row 0 = top (v = 1), or None.
    normal_space : "tangent" or "object".
    y_down : the tangent map's green points down (DirectX).
    bitangent : "per-pixel" (B = sign * cross(N, T)) or "per-vertex", as baked.
    height : (H, W) float32, object units, positive outward, or None.
    ray_normals : a `--ray-normals` choice: the direction the heights were measured along.
    tangent_basis : "mikktspace" or "mikktspace-blender", as baked (`tangents`).
    ao : (H, W) float32 ambient occlusion, 1 = open, or None.
    color : (H, W, 3) float32 linear RGB albedo in [0, 1] the low-poly's modes take as
        their diffuse colour (`color_map_values`: a colour map's colours, a unit map's
        grey, a curvature's grey, a position's rgb), or None.
    """

    normal: np.ndarray | None = None
    normal_space: str = "tangent"
    y_down: bool = False
    bitangent: str = "per-pixel"
    height: np.ndarray | None = None
    ray_normals: str = BakeSettings.ray_normals
    tangent_basis: str = "mikktspace"
    ao: np.ndarray | None = None
    color: np.ndarray | None = None


def color_map_values(path: str | os.PathLike) -> np.ndarray:
    """(H, W, 3) float32 linear colours in [0, 1] of a map shown as a surface's colour: a
    colour map's linear RGB (texture, vertex-color, id: sRGB PNGs decoded; an image without
    ``bakecli:map`` is read as one), a unit map's values (grey), a scaled map's stored
    values (its quantity mapped back into [0, 1] by the terms it records: a curvature's
    0.5 = flat, a position's rgb = xyz in its box), clamped. Raises `InputError` for a
    normal or height map, which are not colours."""
    from ..imagefile import DECODE_BYTES_PER_TEXEL, read_image
    from ..mapfile import decode_map

    try:
        pixels, meta, is_float = read_image(path, work_per_texel=DECODE_BYTES_PER_TEXEL)
        m = decode_map(path, pixels, meta, is_float,
                       None if meta.get("bakecli:map") else "color")
    except MemoryError:  # the estimate fell short: still one line naming the file
        raise InputError("out of memory decoding the map", path) from None
    del pixels
    if m.kind not in ("color", "unit", "scaled"):
        raise InputError(f"a {m.map_name or m.kind} map is not shown as a colour (give a "
                         "colour, unit or scaled map: texture, vertex-color, id, ao, "
                         "curvature, position, ...)", path)
    values = m.values.reshape(m.values.shape[:2] + (-1,)).astype(np.float32)
    if m.kind == "scaled":  # back to the stored [0, 1] (float terms: no code step)
        from ..maps.codecs import SCALED

        terms = SCALED.decode_terms(m.meta, True, 0, values.shape[2])
        for c, t in enumerate(terms):
            values[..., c] = (values[..., c] - t.offset) / t.scale
    np.clip(values, 0.0, 1.0, out=values)
    return np.ascontiguousarray(np.broadcast_to(values, values.shape[:2] + (3,))
                                if values.shape[2] == 1 else values[..., :3])


def read_maps(normal_path: str | os.PathLike | None,
              height_path: str | os.PathLike | None = None, *,
              space: str | None = None, y_down: bool | None = None,
              height_range: tuple[float, float] | None = None,
              ao_path: str | os.PathLike | None = None,
              color_path: str | os.PathLike | None = None) -> PreviewMaps:
    """Read a normal map, a height map and/or an ao map with what their metadata says
    about them.

    space : "tangent" or "object"; None reads ``bakecli:map`` (normal-tangent or
        normal-object) and assumes tangent space for maps without it.
    y_down : None reads the bake settings (``y_down``) or ``bakecli:convention``
        (OpenGL when neither is there).
    height_range : (lo, hi) object units for an 8/16-bit height map without
        ``bakecli:height_range``; otherwise such a map is refused (its units are unknown).

    ao_path : an ao map (`maps.kinds.ao`: read as a unit map, values in [0, 1]).
    color_path : a map shown as the surface's colour (`color_map_values`: a colour, unit
        or scaled map).

    Raises `InputError` naming the file for a map that cannot be read, or a height, ao or
    colour map of another size than the others.
    """
    from ..heightmap import read_height_map
    from ..mapfile import read_map

    if any(UDIM_TOKEN in str(p) for p in (normal_path, height_path, ao_path) if p):
        return _read_tile_sets(normal_path, height_path, space=space, y_down=y_down,
                               height_range=height_range, ao_path=ao_path)
    maps = PreviewMaps()
    if normal_path is not None:
        m = read_map(normal_path, kind="normal")
        maps.normal = m.values
        maps.normal_space = space or m.space
        maps.y_down = m.y_down if y_down is None else bool(y_down)
        maps.bitangent = m.bitangent
        maps.tangent_basis = m.tangent_basis
        maps.ray_normals = str(m.settings.get("ray_normals", BakeSettings.ray_normals))
    if height_path is not None:
        height, info = read_height_map(height_path, height_range=height_range)
        if info.units != "object":
            raise InputError("8/16-bit height map without bakecli:height_range: its units "
                             "are unknown; give --height-range LO,HI (object units)",
                             height_path)
        if maps.normal is not None and height.shape != maps.normal.shape[:2]:
            nh, nw = maps.normal.shape[:2]
            raise InputError(f"height map is {height.shape[1]}x{height.shape[0]}, the normal "
                             f"map {normal_path} is {nw}x{nh}: a preview applies maps of one "
                             "size", height_path)
        maps.height = height
        if info.settings:
            maps.ray_normals = str(info.settings.get("ray_normals", maps.ray_normals))
    if ao_path is not None:
        ao = read_map(ao_path, kind="unit").values
        shapes = [(n, m.shape[:2]) for n, m in ((normal_path, maps.normal),
                                                (height_path, maps.height)) if m is not None]
        for other, shape in shapes:
            if ao.shape != shape:
                raise InputError(f"ao map is {ao.shape[1]}x{ao.shape[0]}, the map {other} is "
                                 f"{shape[1]}x{shape[0]}: a preview applies maps of one size",
                                 ao_path)
        maps.ao = ao
    if color_path is not None:
        color = color_map_values(color_path)
        for other, m in ((normal_path, maps.normal), (height_path, maps.height),
                         (ao_path, maps.ao)):
            if m is not None and color.shape[:2] != m.shape[:2]:
                raise InputError(f"colour map is {color.shape[1]}x{color.shape[0]}, the map "
                                 f"{other} is {m.shape[1]}x{m.shape[0]}: a preview applies "
                                 "maps of one size", color_path)
        maps.color = color
    return maps


def _read_tile_sets(normal_path, height_path, *, space, y_down, height_range,
                    ao_path) -> PreviewMaps:
    """`read_maps` of UDIM sets (paths holding ``<UDIM>``): each map given must be one,
    and the sets must hold the same tiles; every tile is read as `read_maps` reads one
    map (the first tile's metadata gives the conventions), and the maps are
    `udim.TileImages`, each UV sampling its tile's."""
    from ..udim import TileImages, expand_tile_set, same_tiles

    given = {k: p for k, p in (("normal", normal_path), ("height", height_path),
                               ("ao", ao_path)) if p is not None}
    for path in given.values():
        if UDIM_TOKEN not in str(path):
            raise InputError(f"beside a UDIM set, this map must be one too (a path holding "
                             f"{UDIM_TOKEN})", path)
    files = {k: expand_tile_set(p) for k, p in given.items()}
    first = next(iter(files))
    for k in files:
        same_tiles(files[first], files[k], given[first], given[k], given[k])
    per_tile = {n: read_maps(*(files[k][n] if k in files else None
                               for k in ("normal", "height")), space=space, y_down=y_down,
                             height_range=height_range,
                             ao_path=files["ao"][n] if "ao" in files else None)
                for n in files[first]}
    maps = next(iter(per_tile.values()))
    flat = {"tangent": (0.0, 0.0, 1.0), "object": 0.0}[maps.normal_space]
    for key, missing in (("normal", flat), ("height", 0.0), ("ao", 1.0)):
        if key in files:
            setattr(maps, key, TileImages({n: getattr(m, key) for n, m in per_tile.items()},
                                          missing))
    return maps


def flat_normal_map(size: int = 4) -> np.ndarray:
    """A tangent-space map of (0, 0, 1) everywhere: (size, size, 3) float32."""
    m = np.zeros((size, size, 3), np.float32)
    m[..., 2] = 1.0
    return m
