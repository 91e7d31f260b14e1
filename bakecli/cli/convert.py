"""convert.py: `bakecli convert MAP LOW -o OUT --to tangent|object`, over bakecli.convert."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ..errors import InputError
from ..settings import (
    SPACES,
    canonical_json,
    default_padding,
    resolve_target,
)
from .options import (
    bitangent_option,
    echo_json,
    json_option,
    map_output_options,
    output_encoding,
    say,
    tangent_basis_option,
    target_option,
    y_down_option,
)

if TYPE_CHECKING:
    from ..mapfile import MapFile

log = logging.getLogger("bakecli")


@click.command("convert")
@click.argument("map_path", metavar="MAP", type=click.Path())
@click.argument("low", type=click.Path())
@click.option("-o", "--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Converted map to write (.exr or .png).")
@click.option("--to", "to", required=True, type=click.Choice(SPACES),
              help="Target space: tangent (MAP is object space) or object (MAP is tangent "
              "space).")
@y_down_option
@bitangent_option("Bitangent of the tangent-space side")
@target_option("Engine preset for the tangent-space side: sets --y-down, --bitangent and "
               "--tangent-basis.")
@tangent_basis_option
@click.option("--padding", type=int, default=None, metavar="PX",
              help="Texels around the UV islands converted with the nearest island texel's "
              "frame. Default: the map's bake padding (metadata), else the bake's default "
              "(max(2, round(max(W, H) / 128)): 16 at 2048).")
@map_output_options
@json_option
def command(map_path, low, out_path, to, y_down, bitangent, target, tangent_basis, padding,
            fmt, bit_depth, exr_compression, normal_encoding, as_json) -> None:
    """Convert the normal map MAP between object space and LOW's tangent space.

    LOW is the low-poly the map was baked on, with the same UVs and normals (after a bake
    that unwrapped, <low>_unwrapped.obj). Each texel uses LOW's MikkTSpace frame at its
    centre; padding texels use their nearest island texel's frame. When MAP is a
    tangent-space bakecli map, its metadata gives --y-down, --bitangent and
    --tangent-basis unless set. MAP may be a UDIM set, a path holding <UDIM> (quote
    it), with -o holding <UDIM> too: every tile is converted with LOW's faces in it.
    MAP is decoded by its bakecli:normal_encoding (maps without it: EXR raw, PNG
    rgb = n*0.5+0.5).

    \b
    Examples:
      bakecli convert out/crate_low_normal_object.exr crate_low.obj \\
          -o out/crate_normal_unreal.png --to tangent --target unreal
      bakecli convert wrong_space.png crate_low.obj -o object.exr --to object
    """
    from ..atomic import atomic_batch
    from ..mesh.meshio import load_mesh
    from ..samefile import refuse_overwrite
    from ..udim import tile_outputs

    out = Path(out_path)
    fmt, depth, compression, encoding = output_encoding(out, fmt, bit_depth, exr_compression,
                                                        normal_encoding)
    jobs = tile_outputs(map_path, out)
    for _, src, dst in jobs:
        refuse_overwrite([dst], [src], "input map")
        refuse_overwrite([dst], [low], "low-poly")
    if padding is not None and padding < 0:
        raise InputError(f"--padding {padding} must be >= 0 texels")
    low_mesh = load_mesh(low, role="low-poly")
    frames: dict[str, object] = {}  # the low-poly's frames per tangent basis
    flags = (y_down, bitangent, tangent_basis, target)
    with atomic_batch():  # a UDIM set's tiles land together
        docs = [_convert_file(src, dst, tile, low, low_mesh, frames, to, flags, padding,
                              (fmt, depth, compression, encoding)) for tile, src, dst in jobs]
    doc = docs[0] if len(docs) == 1 and jobs[0][0] is None else {
        "ok": True, "files": [d["file"] for d in docs], "to": to,
        "udim": {"tiles": {str(t): d for (t, _, _), d in zip(jobs, docs, strict=True)}}}
    if as_json:
        echo_json(doc)
    else:
        for d in docs:
            w, h = d["size"]
            say(f"wrote {d['file']} ({w}x{h}, {to} space, {d['texels_covered']:,} texels "
                f"on the UVs, {d['texels_padded']:,} padding texels)")


def _convert_file(map_path: Path, out: Path, tile: int | None, low: str, low_mesh,
                  frames: dict, to: str, flags: tuple, padding: int | None,
                  encoding_of: tuple) -> dict:
    """Convert one map (of UDIM tile `tile`: the low-poly's faces rasterised with the
    tile's offset) and write it; returns its --json document."""
    from ..convert import CONVERT_BYTES_PER_TEXEL, convert_normal_map
    from ..frames import low_frames
    from ..mapfile import NORMAL_MAP_OF_SPACE, conventions_metadata, read_map, write_map

    fmt, depth, compression, encoding = encoding_of
    source = read_map(map_path, kind="normal", work_per_texel=CONVERT_BYTES_PER_TEXEL)
    kind = source.map_name
    if kind == NORMAL_MAP_OF_SPACE[to]:
        raise InputError(f"map is already {to}-space ({kind}, from its metadata)", map_path)
    source_settings = source.settings
    y_down, bitangent, basis = _tangent_side(to, *flags, source)
    w, h = source.size
    if padding is None:
        padding = source_settings.get("padding") if isinstance(
            source_settings.get("padding"), int) else default_padding((w, h))
    if basis not in frames:
        frames[basis] = low_frames(low_mesh, basis=basis)
    converted, report = convert_normal_map(source.values, low_mesh, to, y_down=y_down,
                                           bitangent=bitangent, radius=padding,
                                           frames=frames[basis], tile=tile)
    if report.covered == 0:
        where = f" (UDIM tile {tile})" if tile is not None else ""
        raise InputError(f"the low-poly's UVs cover no texel of this {w}x{h} map{where}; "
                         "is it the mesh the map was baked on?", low)

    settings = dict(source_settings)
    settings.update({"size": [w, h], "maps": [NORMAL_MAP_OF_SPACE[to]], "format": fmt,
                     "bit_depth": depth, "exr_compression": compression,
                     "normal_encoding": encoding, "padding": padding})
    extra = {
        "converted_from": str(map_path),
        "low_poly": str(low),
    }
    if "bakecli:udim" in source.meta:
        extra["udim"] = json.loads(source.meta["bakecli:udim"])
    if to == "tangent":
        settings.update({"y_down": y_down, "bitangent": bitangent, "tangent_basis": basis})
        extra.update(conventions_metadata(y_down, bitangent, basis))
    write_map(out, NORMAL_MAP_OF_SPACE[to], converted, fmt=fmt, bit_depth=depth,
              settings_json=canonical_json(settings), extra=extra, compression=compression,
              normal_encoding=encoding)
    return {"ok": True, "file": str(out), "to": to, "size": [w, h], "y_down": y_down,
            "bitangent": bitangent, **report.as_dict()}


def _tangent_side(to: str, y_down: bool | None, bitangent: str | None, basis: str | None,
                  target: str | None, source: MapFile) -> tuple[bool, str, str]:
    """(y_down, bitangent, tangent_basis) of the tangent-space side: each flag, else
    --target's preset (`settings.resolve_target`), else (when MAP is the tangent-space
    side) what its metadata records (`MapFile.recorded`), else OpenGL, per-pixel and
    mikktspace. A flag or preset that contradicts the metadata wins, with a warning."""
    from ..mapfile import Conventions

    given = resolve_target(target, y_down, bitangent, basis)
    rec = source.recorded if to == "object" else Conventions()
    chosen = []
    for name, flag, stored in zip(("--y-down", "--bitangent", "--tangent-basis"), given,
                                  (rec.y_down, rec.bitangent, rec.tangent_basis), strict=True):
        if flag is not None and stored is not None and flag != stored:
            log.warning("%s: %s %s differs from the map's metadata (%s)", source.path, name,
                        flag, stored)
        chosen.append(stored if flag is None else flag)
    y, b, t = chosen
    return bool(y), b or "per-pixel", t or "mikktspace"
