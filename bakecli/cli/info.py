"""info.py: `bakecli info MAP`, a map's size, format, value ranges and bake settings."""

from __future__ import annotations

import json

import click

from .options import echo_json, json_option


@click.command("info")
@click.argument("map_path", metavar="MAP", type=click.Path())
@json_option
def command(map_path, as_json) -> None:
    """Show MAP's size, file format, channels, stored type, value ranges and the bake
    settings stored in its metadata. MAP may be a UDIM set, a path holding <UDIM>
    (quote it): every tile is shown, and the set's tiles, missing tiles and height
    ranges."""
    from ..info import describe_map, describe_map_set, finite_or_null
    from ..udim import UDIM_TOKEN

    if UDIM_TOKEN in str(map_path):
        doc = describe_map_set(map_path)
        if as_json:
            echo_json(finite_or_null(doc))
            return
        _show_set(doc)
        return
    info = describe_map(map_path)
    if as_json:
        echo_json(finite_or_null(info))
        return
    _show(info)


def _show_set(doc: dict) -> None:
    """The set's summary line, its missing tiles and height ranges, then every tile."""
    from ..errors import shown

    udim = doc["udim"]
    say = click.echo
    say(f"{shown(doc['path'])}: UDIM set of {len(udim['tiles'])} tiles "
        f"({', '.join(udim['tiles'])})")
    if udim["missing"]:
        say(f"  MISSING: tiles {', '.join(map(str, udim['missing']))} (named in the maps' "
            "bakecli:udim, no file)")
    if len(udim["height_ranges"]) > 1:
        say(f"  the tiles' height ranges differ: {udim['height_ranges']} (not one field)")
    elif udim["height_ranges"]:
        lo, hi = udim["height_ranges"][0]
        say(f"  one height range in every tile: {lo:.6g} .. {hi:.6g} object units")
    for info in udim["tiles"].values():
        _show(info)


def _show(info: dict) -> None:
    """One map's lines."""
    from ..errors import shown

    w, h = info["size"]
    say = click.echo
    say(f"{shown(info['path'])}: {w}x{h} {info['format']}, {len(info['channels'])} channels "
        f"({','.join(info['channels'])}), {info['dtype']}")
    if "values_not_read" in info:
        say(f"  values not read: {info['values_not_read']}")
    for name, (lo, hi) in info["ranges"].items():
        say(f"  {name}: stored values {_span(lo, hi)}")
    if "nonfinite" in info:
        bad = info["nonfinite"]
        say(f"  non-finite: {bad['texels']:,} texels ({bad['nan']:,} NaN, {bad['inf']:,} inf "
            "values)")
    if "normal_encoding" in info:
        how = {"encoded": "rgb = n*0.5+0.5", "raw": "raw vector"}[info["normal_encoding"]]
        recorded = "" if "normal_encoding" in info["bakecli"] else (
            " (no bakecli:normal_encoding: read as maps of this type were written before it)")
        say(f"  normal encoding: {how}{recorded}")
    if "kind" in info:
        for name, (lo, hi) in info["decoded_ranges"].items():
            unit = " object units" if info["kind"] == "height" else ""
            say(f"  decoded {name}: {_span(lo, hi)}{unit}")
    if "decode" in info:
        dec = info["decode"]
        say(f"  decode ({info['kind']}; stored: {dec['stored']}): value = stored * scale "
            "+ offset")
        for name, t in dec["channels"].items():
            say(f"    {name}: scale {t['scale']:.9g}, offset {t['offset']:.9g} ({t['unit']})")
    meta = dict(info["bakecli"])
    settings = meta.pop("settings", None)
    if not meta and settings is None:
        say("  no bakecli metadata (not baked by bakecli?)")
    for key, value in meta.items():
        say(f"  {key}: {value if isinstance(value, str) else json.dumps(value)}")
    if isinstance(settings, dict):
        say("  settings:")
        for key, value in sorted(settings.items()):
            say(f"    {key} = {json.dumps(value)}")
    for key, value in info["attributes"].items():
        say(f"  ({key}: {value})")


def _span(lo: float | None, hi: float | None) -> str:
    """"lo .. hi" of a finite range, or what stands for one whose values are all NaN/inf."""
    return "no finite value" if lo is None else f"{lo:.6g} .. {hi:.6g}"
