"""options.py: click options shared by several subcommands, so a flag means one thing.

| option           | commands                        | meaning                              |
|------------------|---------------------------------|--------------------------------------|
| --size           | bake, convert, preview          | WIDTH[xHEIGHT] in texels / pixels    |
| --y-down         | bake, convert, height2normal    | DirectX green-down normal maps       |
| --format         | bake, convert, height2normal    | exr or png                           |
| --bit-depth      | bake, convert, height2normal    | png 8/16, exr 16 (half)/32 (float)   |
| --exr-compression| bake, convert, height2normal    | lossless EXR codec (default zip)     |
| --normal-encoding| bake, convert, height2normal    | EXR normals n*0.5+0.5 (default) / raw|
| --tangent-basis  | bake, convert                   | mikktspace.c or Blender's pairing    |
| --json           | bake, check, info, batch        | one JSON document on stdout          |
| --config         | bake                            | TOML file of option defaults         |
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ..errors import InputError


def size_option(default: str | None = "2048", help_text: str | None = None) -> Callable:
    return click.option(
        "--size", default=default, show_default=True, metavar="W[xH]",
        help=help_text or "Map size in texels: 2048 (square) or 2048x1024 (width x height).",
    )


y_down_option = click.option(
    "--y-down", is_flag=True, default=None,
    help="DirectX convention: green points down (-V). Default: OpenGL, green up (+V).",
)
format_option = click.option(
    "--format", "fmt", type=click.Choice(["exr", "png"]), default="exr", show_default=True,
    help="exr: float; png: 8/16-bit linear (not sRGB). Normals are rgb = n*0.5+0.5 in "
    "both (see --normal-encoding); heights are object units in EXR.",
)
bit_depth_option = click.option(
    "--bit-depth", type=click.Choice(["8", "16", "32"]), default=None,
    help="png: 8 or 16 (default 16); exr: 16 (half) or 32 (float, default).",
)
exr_compression_option = click.option(
    "--exr-compression", type=click.Choice(["zip", "zips", "piz", "rle", "none"]), default=None,
    help="EXR compression, all lossless: zip (default), zips, piz (small files for noisy "
    "maps), rle, none (fastest to write, largest files).",
)
normal_encoding_option = click.option(
    "--normal-encoding", type=click.Choice(["encoded", "raw"]), default=None,
    help="Normal maps: encoded rgb = n*0.5+0.5 (default, as engines and Blender's Normal "
    "Map node decode any image) or raw: the unit vector itself (EXR only).",
)
tangent_basis_option = click.option(
    "--tangent-basis", type=click.Choice(["mikktspace", "mikktspace-blender"]), default=None,
    help="Tangent basis: mikktspace (mikktspace.c bit for bit: Unity, Unreal, Godot, most "
    "tools) or mikktspace-blender (every twin edge paired, as Blender's MikkTSpace). "
    "Default: --target blender's, else mikktspace.",
)
json_option = click.option(
    "--json", "as_json", is_flag=True, help="Print one JSON document on stdout (sorted keys).",
)


def echo_json(doc: Any) -> None:
    """Write `doc` to stdout as one JSON document with sorted keys (at most one per run:
    the error boundary in main.py prints a failure document only if none was)."""
    global json_printed
    sys.stdout.write(json.dumps(doc, sort_keys=True, indent=2, default=_to_json) + "\n")
    sys.stdout.flush()
    json_printed = True


#: Whether this run printed its --json document yet (see `echo_json`).
json_printed = False


def say(text: str) -> None:
    """A status line on stderr ("bakecli: wrote ..."): shown unless -q."""
    ctx = click.get_current_context(silent=True)
    root = ctx.find_root() if ctx is not None else None
    if ((root.obj or {}).get("verbosity", 0) if root is not None else 0) >= 0:
        click.echo(text, err=True)


def _to_json(obj: Any) -> Any:
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def load_config(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """--config FILE: TOML keys (option names, with - or _) become the command's defaults;
    options given on the command line win."""
    if not value:
        return value
    from ..settings import read_toml

    path = Path(value)
    data = read_toml(path, "config file")
    if "bake" in data and isinstance(data["bake"], dict):
        data = data["bake"]
    # a key is an option's long name (out, bit-depth) or its parameter name (out_dir)
    known = {}
    for p in ctx.command.params:
        if isinstance(p, click.Option):
            known[p.name] = p.name
            for opt in p.opts:
                known[opt.lstrip("-").replace("-", "_")] = p.name
    flags = {p.name for p in ctx.command.params
             if isinstance(p, click.Option) and (p.is_flag or p.type is click.BOOL)}
    defaults = {}
    for key, val in data.items():
        name = known.get(key.replace("-", "_"))
        if name is None:
            raise InputError(f"unknown setting {key!r}", path)
        if name in flags and not isinstance(val, bool):
            raise InputError(f"setting {key!r} = {val!r} must be true or false", path)
        if isinstance(val, dict):
            raise InputError(f"setting {key!r} must be a value or a list, not a table", path)
        if isinstance(val, list):
            val = ",".join(str(v) for v in val)
        defaults[name] = val
    ctx.default_map = {**(ctx.default_map or {}), **defaults}
    ctx.meta["bakecli.config"] = str(path)  # an input of the bake, for --depfile
    return value


config_option = click.option(
    "--config", type=click.Path(dir_okay=False), callback=load_config, is_eager=True,
    expose_value=False, help="TOML file with option defaults (same names as the options; "
    "options on the command line win).",
)


def parse_pair(value: str | None, option: str) -> tuple[float, float] | None:
    """"LO,HI" -> (lo, hi)."""
    if value is None:
        return None
    try:
        lo, hi = (float(x) for x in value.split(","))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not LO,HI", param_hint=option) from None
    return lo, hi


MAP_FORMATS = {".exr": "exr", ".png": "png"}


def output_format(out: Path, fmt: str | None) -> str:
    """The map format to write to `out`: --format, else the extension; they must agree."""
    inferred = MAP_FORMATS.get(out.suffix.lower())
    if fmt is None:
        if inferred is None:
            raise InputError("cannot tell the format from the extension; use .exr or .png, "
                             "or --format", out)
        return inferred
    if inferred is not None and inferred != fmt:
        raise InputError(f"--format {fmt} contradicts the extension {out.suffix!r}", out)
    return fmt
