"""preview.py: `bakecli preview LOW --normal-map N [--height-map H] [--high HIGH] -o OUT.png`.

A thin layer over `bakecli.preview.preview`: parse the options, read the meshes and maps,
render, write the PNG, print the similarity figures.
"""

from __future__ import annotations

import click

from ..settings import PREVIEW_MODES
from .options import (
    echo_json,
    height_range_option,
    high_option,
    json_option,
    say,
    size_option,
    y_down_option,
)

MODE_CHOICES = (*PREVIEW_MODES, "sheet")


@click.command("preview")
@click.argument("low", type=click.Path())
@click.option("--normal-map", "normal_map", type=click.Path(), default=None,
              help="Normal map baked for LOW (tangent or object space, read from its "
              "metadata; untagged maps are taken as tangent space).")
@click.option("--height-map", "height_map", type=click.Path(), default=None,
              help="Height map baked for LOW (EXR object units, or PNG with "
              "bakecli:height_range); needed by parallax, pom and displacement.")
@click.option("--ao-map", "ao_map", type=click.Path(), default=None,
              help="Ambient occlusion map baked for LOW (--maps ao): darkens the ambient "
              "term of the low-poly's modes.")
@click.option("--color-map", "color_map", type=click.Path(), default=None,
              help="A map baked for LOW shown as the low-poly's colour (albedo) in its "
              "modes: a colour map (texture, vertex-color, id), a unit map (ao, opacity: "
              "grey) or a scaled one (curvature grey, 0.5 = flat; position rgb = xyz in its "
              "box).")
@high_option("The high-poly: the `high` reference mode, and the similarity figures.")
@click.option("--mode", type=click.Choice(MODE_CHOICES), default="sheet", show_default=True,
              help="What to render; sheet: every mode the inputs allow, labelled, side by "
              "side.")
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Output PNG (8-bit sRGB: a picture for people, not a map).")
@click.option("--light", default=None, metavar="X,Y,Z",
              help="Direction towards the light, object space (default: from behind the "
              "camera, above it and to its left).")
@click.option("--view", default="35,25", show_default=True, metavar="AZIMUTH,ELEVATION",
              help="Orbit camera angles in degrees; Z is up, azimuth 0 looks from -Y, 90 "
              "from +X.")
@size_option(default="640x480", help_text="Image size in pixels, W[xH] (per panel for "
             "a sheet).")
@click.option("--zoom", type=float, default=1.0, show_default=True,
              help="Narrow the field of view by this factor (a close-up of the centre).")
@click.option("--pom-steps", type=int, default=32, show_default=True,
              help="Linear steps of the parallax occlusion ray march.")
@click.option("--parallax-scale", type=float, default=1.0, show_default=True,
              help="Multiplies the heights in parallax, pom and displacement (1: the "
              "baked object units, geometrically right).")
@click.option("--level", type=int, default=None,
              help="displacement: uniform subdivision level (4^N triangles per face).")
@click.option("--max-edge", type=float, default=None, metavar="L",
              help="displacement: split edges longer than L object units (default: two "
              "pixels at the object's distance from the camera).")
@y_down_option
@height_range_option("Object units of an 8/16-bit height map without bakecli:height_range.")
@json_option
def command(low, normal_map, height_map, ao_map, color_map, high, mode, out, light, view,
            size, zoom, pom_steps, parallax_scale, level, max_edge, y_down, height_range,
            as_json) -> None:
    """Render LOW with its baked maps on the CPU (Embree ray casting), to a PNG.

    \b
    Modes: flat (LOW's own normals), normal (normal mapping, Lambert + Blinn-Phong),
    parallax (uv + h * d), pom (parallax occlusion ray march), displacement (tessellated
    and displaced LOW, its own smooth normals), high (the high-poly), sheet (all of them).
    With --high, prints per mode the PSNR and mean colour error against the high render,
    over the pixels where either image shows the object, as lines
    `similarity mode=M psnr_db=P mean_error=E pixels=N` (mean error in 8-bit levels).
    """
    from ..mesh.meshio import load_mesh
    from ..preview import Shading, preview, read_maps
    from ..samefile import refuse_overwrite
    from ..settings import parse_height_range, parse_size

    refuse_overwrite([out], [low, normal_map, height_map, ao_map, color_map, high], "input")
    light_dir = _parse_vector(light, "--light", 3) if light else None
    az, el = _parse_vector(view, "--view", 2)
    maps = read_maps(normal_map, height_map, y_down=y_down,
                     height_range=parse_height_range(height_range), ao_path=ao_map,
                     color_path=color_map)
    low_mesh = load_mesh(low, role="low-poly")
    high_mesh = load_mesh(high, role="high-poly") if high else None
    result = preview(
        low_mesh, maps, mode, high=high_mesh, size=parse_size(size), view=(az, el),
        shading=Shading(light=light_dir), pom_steps=pom_steps, height_scale=parallax_scale,
        level=level, max_edge=max_edge, zoom=zoom, out=out)
    if as_json:
        echo_json({"ok": True, "output": out, "mode": mode, **result.stats,
                   "similarity": result.similarity})
        return
    for m, s in result.similarity.items():
        psnr = "inf" if s["psnr_db"] is None else f"{s['psnr_db']:.3f}"
        click.echo(f"similarity mode={m} psnr_db={psnr} mean_error={s['mean_error']:.3f} "
                   f"pixels={s['pixels']}")
    h, w = result.image.shape[:2]
    say(f"wrote {out} ({mode}, {w}x{h} sRGB PNG)")


def _parse_vector(text: str, option: str, count: int) -> tuple[float, ...]:
    """"1,2,3" -> (1.0, 2.0, 3.0), exactly `count` finite numbers."""
    import math

    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        shape = ",".join("XYZ"[:count]) if count == 3 else "AZIMUTH,ELEVATION"
        raise click.BadParameter(f"{text!r} is not {shape}", param_hint=option)
    return values
