"""convert.py: `bakecli convert MAP LOW -o OUT --to tangent|object`, over bakecli.convert."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import click

from ..errors import InputError
from ..settings import (
    TARGET_TANGENT_BASES,
    TARGETS,
    check_exr_compression,
    check_normal_encoding,
    resolve_bit_depth,
)
from .options import (
    bit_depth_option,
    echo_json,
    exr_compression_option,
    json_option,
    normal_encoding_option,
    output_format,
    say,
    tangent_basis_option,
    y_down_option,
)

log = logging.getLogger("bakecli")

_MAP_OF_SPACE = {"tangent": "normal-tangent", "object": "normal-object"}


@click.command("convert")
@click.argument("map_path", metavar="MAP", type=click.Path())
@click.argument("low", type=click.Path())
@click.option("-o", "--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Converted map to write (.exr or .png).")
@click.option("--to", "to", required=True, type=click.Choice(["tangent", "object"]),
              help="Target space: tangent (MAP is object space) or object (MAP is tangent "
              "space).")
@y_down_option
@click.option("--bitangent", type=click.Choice(["per-pixel", "per-vertex"]), default=None,
              help="Bitangent of the tangent-space side: per-pixel sign*cross(N,T) "
              "(MikkTSpace default) or an interpolated per-vertex bitangent.")
@click.option("--target", type=click.Choice(sorted(TARGETS)), default=None,
              help="Engine preset for the tangent-space side: sets --y-down, --bitangent "
              "and --tangent-basis.")
@tangent_basis_option
@click.option("--padding", type=int, default=None, metavar="PX",
              help="Texels around the UV islands converted with the nearest island texel's "
              "frame. Default: the map's bake padding (metadata), else width/128.")
@click.option("--format", "fmt", type=click.Choice(["exr", "png"]), default=None,
              help="exr (float) or png (8/16-bit linear); normals rgb = n*0.5+0.5 in both "
              "unless --normal-encoding raw. Default: from -o's extension.")
@bit_depth_option
@exr_compression_option
@normal_encoding_option
@json_option
def command(map_path, low, out_path, to, y_down, bitangent, target, tangent_basis, padding,
            fmt, bit_depth, exr_compression, normal_encoding, as_json) -> None:
    """Convert the normal map MAP between object space and LOW's tangent space.

    LOW is the low-poly the map was baked on, with the same UVs and normals (after a bake
    that unwrapped, <low>_unwrapped.obj). Each texel uses LOW's MikkTSpace frame at its
    centre; padding texels use their nearest island texel's frame. When MAP is a
    tangent-space bakecli map, its metadata gives --y-down, --bitangent and
    --tangent-basis unless set.
    MAP is decoded by its bakecli:normal_encoding (maps without it: EXR raw, PNG
    rgb = n*0.5+0.5).

    \b
    Examples:
      bakecli convert out/crate_low_normal_object.exr crate_low.obj \\
          -o out/crate_normal_unreal.png --to tangent --target unreal
      bakecli convert wrong_space.png crate_low.obj -o object.exr --to object
    """
    from ..convert import convert_normal_map, default_radius
    from ..frames import low_frames
    from ..mapfile import read_map, write_map
    from ..meshio import load_mesh

    out = Path(out_path)
    fmt = output_format(out, fmt)
    depth = resolve_bit_depth(fmt, int(bit_depth) if bit_depth else None)
    compression = check_exr_compression(fmt, exr_compression)
    encoding = check_normal_encoding(fmt, normal_encoding)
    from ..samefile import refuse_overwrite

    refuse_overwrite([out], [map_path], "input map")
    refuse_overwrite([out], [low], "low-poly")
    if padding is not None and padding < 0:
        raise InputError(f"--padding {padding} must be >= 0 texels")

    source = read_map(map_path, kind="normal")
    kind = source.map_name
    if kind == _MAP_OF_SPACE[to]:
        raise InputError(f"map is already {to}-space ({kind}, from its metadata)", map_path)
    source_settings = source.settings
    y_down, bitangent = _tangent_conventions(to, y_down, bitangent, target, source,
                                             map_path)
    basis = _tangent_basis(to, tangent_basis, target, source, map_path)
    h, w = source.values.shape[:2]
    if padding is None:
        padding = source_settings.get("padding") if isinstance(
            source_settings.get("padding"), int) else default_radius((w, h))

    low_mesh = load_mesh(low, role="low-poly")
    converted, report = convert_normal_map(source.values, low_mesh, to, y_down=y_down,
                                           bitangent=bitangent, radius=padding,
                                           frames=low_frames(low_mesh, basis=basis))
    if report.covered == 0:
        raise InputError(f"the low-poly's UVs cover no texel of this {w}x{h} map; is it "
                         "the mesh the map was baked on?", low)

    settings = dict(source_settings)
    settings.update({"size": [w, h], "maps": [_MAP_OF_SPACE[to]], "format": fmt,
                     "bit_depth": depth, "exr_compression": compression,
                     "normal_encoding": encoding, "padding": padding})
    if to == "tangent":
        settings.update({"y_down": y_down, "bitangent": bitangent, "tangent_basis": basis})
    extra = {
        "converted_from": str(map_path),
        "low_poly": str(low),
    }
    if to == "tangent":
        extra.update({"tangent_basis": basis, "bitangent": bitangent,
                      "convention": "directx-y-down" if y_down else "opengl-y-up"})
    write_map(out, _MAP_OF_SPACE[to], converted, fmt=fmt, bit_depth=depth,
              settings_json=json.dumps(settings, sort_keys=True, separators=(",", ":")),
              extra=extra, compression=compression, normal_encoding=encoding)
    doc = {"ok": True, "file": str(out), "to": to, "size": [w, h], "y_down": y_down,
           "bitangent": bitangent, **report.as_dict()}
    if as_json:
        echo_json(doc)
    else:
        say(f"bakecli: wrote {out} ({w}x{h}, {to} space, {report.covered:,} texels "
            f"on the UVs, {report.padded:,} padding texels)")


def _tangent_basis(to, given, target, source, map_path) -> str:
    """--tangent-basis of the tangent-space side: the flag, else --target's, else (when
    reading a tangent-space map) the basis its metadata records, else mikktspace."""
    preset = TARGET_TANGENT_BASES.get(target, "mikktspace") if target else None
    basis = given or preset
    if to == "object" and ("bakecli:tangent_basis" in source.meta
                           or "tangent_basis" in source.settings):
        if basis is not None and basis != source.tangent_basis:
            log.warning("%s: --tangent-basis %s differs from the map's metadata (%s)",
                        map_path, basis, source.tangent_basis)
        basis = basis or source.tangent_basis
    return basis or "mikktspace"


def _tangent_conventions(to, y_down, bitangent, target, source, map_path
                         ) -> tuple[bool, str]:
    """--y-down / --bitangent of the tangent-space side: the flags, else --target, else
    (when reading a tangent-space map) what its metadata records (`mapfile.read_map`),
    else OpenGL and per-pixel."""
    preset_y, preset_b = TARGETS.get(target, (None, None))
    y = y_down if y_down is not None else preset_y
    b = bitangent or preset_b
    if to == "object":  # the input is tangent space: its metadata says how it was made
        meta = source.meta
        recorded = "bakecli:convention" in meta or "y_down" in source.settings
        meta_y = source.y_down if recorded else None
        meta_b = source.bitangent if (meta.get("bakecli:bitangent") or source.settings.get(
            "bitangent")) else None
        for name, given, stored in (("--y-down", y, meta_y), ("--bitangent", b, meta_b)):
            if given is not None and stored is not None and given != stored:
                log.warning("%s: %s %s differs from the map's metadata (%s)", map_path, name,
                            given, stored)
        y = meta_y if y is None else y
        b = meta_b if b is None else b
    return bool(y), b or "per-pixel"


