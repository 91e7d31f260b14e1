"""options.py: click options shared by several subcommands, so a flag means one thing.

Their choices come from bakecli.settings (the single source: a new format, codec, basis
or engine preset there is a new choice here).

| option            | commands                              | meaning                            |
|-------------------|---------------------------------------|------------------------------------|
| --size            | bake, preview                         | WIDTH[xHEIGHT] in texels / pixels  |
| --y-down          | bake, convert, height2normal, preview | DirectX green-down normal maps     |
| --bitangent       | bake, convert                         | per-pixel or per-vertex bitangent  |
| --target          | bake, convert                         | sets y-down, bitangent and basis   |
| --tangent-basis   | bake, convert                         | mikktspace.c or Blender's pairing  |
| --format          | bake, convert, height2normal          | exr or png                         |
| --bit-depth       | bake, convert, height2normal          | png 8/16, exr 16 (half)/32 (float) |
| --exr-compression | bake, convert, height2normal          | lossless EXR codec (default zip)   |
| --normal-encoding | bake, convert, height2normal          | EXR normals n*0.5+0.5 / raw        |
| --height-range    | bake, preview                         | LO,HI: a PNG height map's range    |
| --high            | displace, preview                     | the high-poly to compare with      |
| --wrap/--clamp    | displace, height2normal               | border addressing (default wrap)   |
| --json            | all but height2normal                 | one JSON document on stdout        |
| --config          | bake                                  | TOML file of option defaults       |
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ..errors import InputError
from ..settings import (
    BIT_DEPTHS,
    BITANGENT_MODES,
    EXR_COMPRESSIONS,
    FORMATS,
    NORMAL_ENCODINGS,
    TANGENT_BASES,
    TARGETS,
    WRAP_DEFAULT,
)


def size_option(default: str | None = "2048", help_text: str | None = None) -> Callable:
    return click.option(
        "--size", default=default, show_default=True, metavar="W[xH]",
        help=help_text or "Map size in texels: 2048 (square) or 2048x1024 (width x height).",
    )


y_down_option = click.option(
    "--y-down", is_flag=True, default=None,
    help="DirectX convention: green points down (-V). Default: OpenGL, green up (+V).",
)


def format_option(from_extension: bool = False) -> Callable:
    """--format: "exr" by default (bake), or from -o's extension (`output_format`)."""
    return click.option(
        "--format", "fmt", type=click.Choice(FORMATS), default=None if from_extension
        else FORMATS[0], show_default=not from_extension,
        help="exr: float; png: 8/16-bit linear (not sRGB). Normals are rgb = n*0.5+0.5 in "
        "both (see --normal-encoding); heights are object units in EXR."
        + (" Default: from -o's extension." if from_extension else ""),
    )


bit_depth_option = click.option(
    "--bit-depth", type=click.Choice(sorted({str(d) for ds in BIT_DEPTHS.values() for d in ds},
                                            key=int)), default=None,
    help="png: 8 or 16 (default 16); exr: 16 (half) or 32 (float, default; a bake's "
    "colour maps, id, vertex-color and texture, default to half).",
)
exr_compression_option = click.option(
    "--exr-compression", type=click.Choice(EXR_COMPRESSIONS), default=None,
    help="EXR compression, all lossless: zip (default), zips, piz (small files for noisy "
    "maps), rle, none (fastest to write, largest files).",
)
normal_encoding_option = click.option(
    "--normal-encoding", type=click.Choice(NORMAL_ENCODINGS), default=None,
    help="Normal maps: encoded rgb = n*0.5+0.5 (default, as engines and Blender's Normal "
    "Map node decode any image) or raw: the unit vector itself (EXR only).",
)
tangent_basis_option = click.option(
    "--tangent-basis", type=click.Choice(TANGENT_BASES), default=None,
    help="Tangent basis: mikktspace (mikktspace.c bit for bit: Unity, Unreal, Godot, most "
    "tools) or mikktspace-blender (every twin edge paired, as Blender's MikkTSpace). "
    "Default: --target blender's, else mikktspace.",
)


def map_output_options(fn: Callable) -> Callable:
    """--format (default: from -o's extension), --bit-depth, --exr-compression and
    --normal-encoding: how convert and height2normal write their normal map (checked by
    `output_encoding`)."""
    return format_option(from_extension=True)(
        bit_depth_option(exr_compression_option(normal_encoding_option(fn))))


def bitangent_option(what: str = "Bitangent as the shader builds it") -> Callable:
    return click.option(
        "--bitangent", type=click.Choice(BITANGENT_MODES), default=None,
        help=f"{what}: per-pixel sign*cross(N,T) (MikkTSpace default) or an interpolated "
        "per-vertex bitangent.",
    )


def target_option(help_text: str) -> Callable:
    return click.option("--target", type=click.Choice(sorted(TARGETS)), default=None,
                        help=help_text)


def height_range_option(help_text: str) -> Callable:
    return click.option("--height-range", default=None, metavar="LO,HI", help=help_text)


def high_option(help_text: str, old_name: str | None = None) -> Callable:
    """--high HIGH, the high-poly a command compares with. `old_name` (displace's
    --compare) stays accepted as a hidden alias, so scripts written for it keep working:
    the command gets it as ``high_alias`` and merges the two with `high_path`."""
    def decorate(fn: Callable) -> Callable:
        if old_name is not None:
            fn = click.option(old_name, "high_alias", type=click.Path(), default=None,
                              hidden=True)(fn)
        return click.option("--high", type=click.Path(), default=None, help=help_text)(fn)
    return decorate


def high_path(high: str | None, high_alias: str | None) -> str | None:
    """The high-poly path of --high or its hidden old name (the same file twice is fine;
    two different ones are a usage error)."""
    if high is not None and high_alias is not None and high != high_alias:
        raise click.UsageError("--compare is the old name of --high; give one of them")
    return high if high is not None else high_alias


def wrap_option(help_text: str = "Texture addressing at the map's borders: repeat, as "
                "engines sample by default, or clamp to the edge texel.") -> Callable:
    return click.option("--wrap/--clamp", default=WRAP_DEFAULT, show_default=True,
                        help=help_text)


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


def verbosity() -> int:
    """The -v count less the -q count of this run (0 outside a command)."""
    ctx = click.get_current_context(silent=True)
    root = ctx.find_root() if ctx is not None else None
    return (root.obj or {}).get("verbosity", 0) if root is not None else 0


def say(text: str) -> None:
    """A status line on stderr, ``bakecli: <text>``, shown unless -q.

    The rule for every command: stdout carries only what the command was asked for (its
    --json document, or a report such as check's, whose last line names its --heatmap,
    and displace's figures), so it can be piped; everything about the run goes to stderr
    through here, and each file a command writes is one such line, ``bakecli: wrote
    PATH`` (bake and batch list every file they wrote; --json documents list them too,
    under "files" or "file"). The line stays one line: control characters and bytes of
    a file name that are not UTF-8 are escaped (`errors.shown`)."""
    from ..errors import shown

    if verbosity() >= 0:
        click.echo(f"bakecli: {shown(text)}", err=True)


def _to_json(obj: Any) -> Any:
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def load_config(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """--config FILE: TOML keys (option names, with - or _) become the command's defaults;
    options given on the command line win.

    The keys sit at the top of the file, or all in one ``[bake]`` table. Every key is
    used or refused (`InputError`, exit 2, naming the key and the file): with a
    ``[bake]`` table, a key above it or another table is an unknown setting (it would
    be ignored); so is ``config`` (one file per bake), and one option given twice
    (``bit-depth`` and ``bit_depth``)."""
    if not value:
        return value
    from ..settings import read_toml

    path = Path(value)
    data = read_toml(path, "config file")
    if "bake" in data and isinstance(data["bake"], dict):
        others = [k for k in data if k != "bake"]
        if others:
            key = others[0]
            table = " (a table)" if isinstance(data[key], dict) else ""
            raise InputError(f"unknown setting {key!r}{table} outside the [bake] table "
                             "(with a [bake] table every setting goes in it)", path)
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
    defaults: dict[str, Any] = {}
    keys: dict[str, str] = {}
    for key, val in data.items():
        name = known.get(key.replace("-", "_"))
        if name is None or name == param.name:
            raise InputError(f"unknown setting {key!r}"
                             + (" (a config file cannot name another; give one --config)"
                                if name == param.name else ""), path)
        if name in keys:
            raise InputError(f"setting {key!r} is also given as {keys[name]!r}; give it "
                             "once", path)
        keys[name] = key
        if name in flags and not isinstance(val, bool):
            raise InputError(f"setting {key!r} = {val!r} must be true or false", path)
        if isinstance(val, dict) and name == "udim_size":  # {1002 = 1024, ...}
            val = ",".join(f"{tile}={size}" for tile, size in val.items())
        elif isinstance(val, dict):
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


def output_encoding(out: Path, fmt: str | None, bit_depth: str | None,
                    exr_compression: str | None, normal_encoding: str | None
                    ) -> tuple[str, int, str, str]:
    """(format, bit depth, EXR codec, normal encoding) a command writes the normal map
    `out` with: --format or the extension (`output_format`), then --bit-depth,
    --exr-compression and --normal-encoding checked against that format, as the bake
    checks them (settings.py)."""
    from ..settings import check_exr_compression, check_normal_encoding, resolve_bit_depth

    fmt = output_format(out, fmt)
    return (fmt, resolve_bit_depth(fmt, int(bit_depth) if bit_depth else None),
            check_exr_compression(fmt, exr_compression),
            check_normal_encoding(fmt, normal_encoding))
