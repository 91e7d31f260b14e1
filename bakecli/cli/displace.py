"""displace.py: `bakecli displace LOW HEIGHT -o OUT`, over bakecli.displace."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..errors import InputError
from ..settings import RAY_NORMALS, BakeSettings
from .options import echo_json, high_option, high_path, json_option, say, wrap_option


@click.command("displace")
@click.argument("low", type=click.Path())
@click.argument("height", type=click.Path())
@click.option("-o", "--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Mesh to write (.obj keeps UVs and normals; .ply, .glb, .stl, .off).")
@click.option("--level", type=click.IntRange(0, 12), default=None,
              help="Uniform subdivision: every triangle becomes 4^N triangles (default 4).")
@click.option("--max-edge", type=float, default=None, metavar="L",
              help="Adaptive subdivision instead: split edges until none is longer than L "
              "object units.")
@click.option("--strength", type=float, default=1.0, show_default=True,
              help="Height scale (EXR heights are object units; a plain 8/16-bit PNG reads "
              "as 0..1).")
@click.option("--ray-normals", type=click.Choice(RAY_NORMALS), default=None,
              help="Displacement directions, as the bake's --ray-normals (default: what the "
              "height map's metadata says it was baked with, else "
              f"{BakeSettings.ray_normals}).")
@wrap_option()
@high_option("High-poly mesh: print the mean and max distance from the displaced surface "
             "to it (--compare, the old name, still works).", old_name="--compare")
@click.option("--points", type=click.IntRange(1, 1_000_000), default=20_000,
              show_default=True, help="With --high: surface points sampled (fixed seed).")
@json_option
def command(low, height, out_path, level, max_edge, strength, ray_normals, wrap, high,
            high_alias, points, as_json) -> None:
    """Tessellate LOW and move its vertices along their normals by the height map HEIGHT.

    The result is the high-poly rebuilt from the bake, for engines without tessellation.
    HEIGHT may be a UDIM set, a path holding <UDIM> (quote it): each vertex reads its
    tile's map.
    Prints `triangles=N` and, with --high, `mean=D max=D` (object units), on stdout.

    \b
    Example:
      bakecli displace rock_low.obj out/rock_low_height.exr -o rock_disp.obj --level 5 \\
          --high rock_high.ply
    """
    from ..displace import compare_to, displace_mesh
    from ..mesh.meshio import MESH_EXTENSIONS, load_mesh, write_mesh

    high = high_path(high, high_alias)
    if level is not None and max_edge is not None:
        raise click.UsageError("--level and --max-edge contradict each other; give one")
    if level is None and max_edge is None:
        level = 4
    out = Path(out_path)
    if out.suffix.lower() not in MESH_EXTENSIONS:
        raise InputError(f"unknown mesh format {out.suffix or '(none)'!r}; use obj, ply, glb, "
                         "stl or off", out)
    from ..samefile import refuse_overwrite

    refuse_overwrite([out], [low, height, high], "input")

    t0 = time.perf_counter()
    low_mesh = load_mesh(low, role="low-poly")
    high_mesh = load_mesh(high, role="high-poly") if high else None
    h, info = _read_heights(height)
    if ray_normals is None:
        ray_normals = str(info.settings.get("ray_normals", BakeSettings.ray_normals))
    if low_mesh.uvs is None:
        raise InputError("low-poly has no UVs; displace needs the UVs the height map was "
                         "baked for (bake writes <low>_unwrapped.obj when it unwraps)", low)
    mesh = displace_mesh(low_mesh, h, level=level, max_edge=max_edge, strength=strength,
                         ray_normals=ray_normals, wrap=wrap)
    write_mesh(mesh, out)
    doc = {"triangles": len(mesh.faces), "vertices": len(mesh.positions), "output": str(out),
           "level": level, "max_edge": max_edge}
    if high_mesh is not None:
        doc.update({k: v for k, v in compare_to(mesh, high_mesh, count=points).items()})
    doc["seconds"] = round(time.perf_counter() - t0, 3)
    if as_json:
        echo_json(doc)
        return
    line = f"triangles={doc['triangles']}"
    if high_mesh is not None:
        line += f" mean={doc['mean']:.6g} max={doc['max']:.6g}"
    click.echo(line)
    say(f"wrote {out} ({doc['vertices']:,} vertices, {doc['seconds']:.2f} s)")


def _read_heights(height: str):
    """The height map HEIGHT (`heightmap.read_height_map`: a normal map is refused,
    naming its kind), or with <UDIM> in it every tile of the set as one
    `udim.TileImages` (each UV displaced by its tile's map) and the first tile's
    metadata."""
    from ..heightmap import read_height_map
    from ..udim import UDIM_TOKEN, TileImages, expand_tile_set

    if UDIM_TOKEN not in str(height):
        return read_height_map(height)
    tiles = {n: read_height_map(p) for n, p in expand_tile_set(height).items()}
    return (TileImages({n: h for n, (h, _) in tiles.items()}),
            next(iter(tiles.values()))[1])
