"""height2normal.py: `bakecli height2normal HEIGHT -o NORMAL`, over bakecli.heightmap."""

from __future__ import annotations

import math
from pathlib import Path

import click

from ..errors import InputError
from ..settings import HEIGHT_METHODS, canonical_json
from .options import (
    map_output_options,
    output_encoding,
    say,
    wrap_option,
    y_down_option,
)


@click.command("height2normal")
@click.argument("height", type=click.Path())
@click.option("-o", "--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Normal map to write (.exr or .png).")
@click.option("--strength", type=float, default=1.0, show_default=True,
              help="Height scale: EXR heights are object units times S; 8/16-bit PNG heights "
              "read as 0..1 times S (a bake's PNG with bakecli:height_range: object units).")
@wrap_option("Border texels: neighbours from the opposite border (repeat addressing, as "
             "engines sample and a tiling texture needs) or the edge texel repeated.")
@click.option("--method", type=click.Choice(HEIGHT_METHODS), default=HEIGHT_METHODS[0],
              show_default=True, help="central differences, or the 3x3 Sobel kernel at the "
              "same derivative scale.")
@y_down_option
@click.option("--extent", default="1", show_default=True, metavar="W[xH]",
              help="Object units the map spans (default the 1x1 UV square; W alone = WxW).")
@map_output_options
def command(height, out_path, strength, wrap, method, y_down, extent, fmt, bit_depth,
            exr_compression, normal_encoding) -> None:
    """Make a tangent-space normal map from the height map HEIGHT (EXR or 8/16-bit PNG).

    HEIGHT may be a UDIM set, a path holding <UDIM> (quote it), with -o holding <UDIM>
    too: every tile's border texels take their neighbours from the adjacent tiles of the
    set (of the same size), so the slopes run across tile borders as inside a tile.

    n = normalize(-dh/dx, -dh/dy, 1) with dh/dx = (h[x+1] - h[x-1]) / 2dx (the
    D3DXComputeNormalMap recipe); +Y follows +V (up the image) unless --y-down.

    \b
    Example:
      bakecli height2normal rock_height.exr -o rock_normal.png --strength 2 --wrap
    """
    from ..heightmap import NORMALS_BYTES_PER_TEXEL, height_to_normal, read_height_map

    out = Path(out_path)
    fmt, depth, compression, encoding = output_encoding(out, fmt, bit_depth, exr_compression,
                                                        normal_encoding)
    ext = _parse_extent(extent)
    if not math.isfinite(strength):
        raise InputError(f"--strength {strength} must be a finite number")
    from ..atomic import atomic_batch
    from ..samefile import refuse_overwrite
    from ..udim import tile_outputs, with_neighbours

    jobs = tile_outputs(height, out)
    for _, src, dst in jobs:
        refuse_overwrite([dst], [src], "input height map")
    read = {n: read_height_map(src, work_per_texel=NORMALS_BYTES_PER_TEXEL)
            for n, src, _ in jobs}
    heights = {n: h for n, (h, _) in read.items()}
    with atomic_batch():  # a UDIM set's tiles land together
        for n, src, dst in jobs:
            h, info = read[n]
            given = h if n is None else with_neighbours(heights, n, wrap)
            try:
                normals = height_to_normal(given, strength=strength, extent=ext, wrap=wrap,
                                           method=method, y_down=bool(y_down),
                                           bordered=n is not None)
            except MemoryError:  # the estimate (NORMALS_BYTES_PER_TEXEL) fell short
                raise InputError(f"out of memory making the normals of a {h.shape[1]}x"
                                 f"{h.shape[0]} height map", src) from None
            _write_normals(dst, src, normals, h, info, n, strength, ext, wrap, method,
                           y_down, (fmt, depth, compression, encoding))


def _write_normals(out: Path, height: Path, normals, h, info, tile: int | None,
                   strength: float, ext: tuple[float, float], wrap: bool, method: str,
                   y_down: bool, encoding_of: tuple) -> None:
    """Write the normals of one height map (of UDIM tile `tile`, whose borders took
    their neighbours from the set's other tiles) with what made them."""
    from ..mapfile import conventions_metadata, write_map

    fmt, depth, compression, encoding = encoding_of
    settings = {
        "command": "height2normal", "source": str(height), "strength": strength,
        "extent": list(ext), "wrap": bool(wrap), "method": method, "y_down": bool(y_down),
        "format": fmt, "bit_depth": depth, "exr_compression": compression,
        "normal_encoding": encoding, "source_units": info.units,
        "source_height_range": list(info.height_range) if info.height_range else None,
        "size": [h.shape[1], h.shape[0]],
    }
    if tile is not None:
        settings["udim_tile"] = tile
    # the frame of the UV square, not a mesh's MikkTSpace basis: recorded as such
    extra = conventions_metadata(bool(y_down), tangent_basis="uv-square (T = +U, B = +V)")
    write_map(out, "normal-tangent", normals, fmt=fmt, bit_depth=depth,
              settings_json=canonical_json(settings), extra=extra, compression=compression,
              normal_encoding=encoding)
    say(f"wrote {out} ({h.shape[1]}x{h.shape[0]}, {method}, "
        f"{'wrap' if wrap else 'clamp'}, strength {strength:g})")


def _parse_extent(text: str) -> tuple[float, float]:
    """"W" or "WxH" (object units) -> (W, H); W alone means W x W."""
    parts = str(text).lower().split("x")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"--extent {text!r} is not W or WxH in object units") from None
    if len(nums) == 1:
        nums = nums * 2
    if len(nums) != 2 or not all(n > 0 and math.isfinite(n) for n in nums):
        raise InputError(f"--extent {text!r} must be one or two positive sizes (W or WxH)")
    return nums[0], nums[1]
