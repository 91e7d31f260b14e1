"""check.py: `bakecli check BAKED REFERENCE`, compare two maps for CI (bakecli.compare).

Exit 0 when the difference is within the limits, 1 when it is not (after printing the
figures), 2 when the maps cannot be compared (unreadable, different sizes or kinds).
"""

from __future__ import annotations

import click

from .options import echo_json, json_option


@click.command("check")
@click.argument("baked", type=click.Path())
@click.argument("reference", type=click.Path())
@click.option("--max-mean-deg", type=float, default=0.5, show_default=True, metavar="DEG",
              help="Normal maps: largest mean angle between the maps' normals, degrees.")
@click.option("--max-p99-deg", type=float, default=3.0, show_default=True, metavar="DEG",
              help="Normal maps: largest 99th-percentile angle, degrees.")
@click.option("--max-height-err", type=float, default=None, metavar="E",
              help="Height maps (object units) and unit maps such as opacity (values in "
              "[0, 1]): largest 99th-percentile |difference|. Default: 1% of the "
              "reference's span.")
@click.option("--mask-from", type=click.Path(), default=None, metavar="MESH",
              help="Compare only texels covered by this mesh's UVs (the low-poly). "
              "Default: texels that are not background in either map.")
@click.option("--heatmap", type=click.Path(dir_okay=False), default=None, metavar="OUT.png",
              help="Write a heat map of the per-texel difference (yellow = at or over the "
              "p99 limit, black = not compared).")
@json_option
def command(baked, reference, max_mean_deg, max_p99_deg, max_height_err, mask_from,
            heatmap, as_json) -> None:
    """Compare BAKED with REFERENCE: normal maps by angle, height maps by value.

    \b
    Example (CI):
      bakecli check out/crate_low_normal_tangent.exr ref/crate_low_normal_tangent.exr \\
          --max-mean-deg 0.5 --max-p99-deg 3 --mask-from crate_low.obj
    """
    from ..compare import compare_maps, load_map, mesh_mask, write_heatmap
    from ..errors import BakeFailed, InputError

    for name, value in (("--max-mean-deg", max_mean_deg), ("--max-p99-deg", max_p99_deg),
                        ("--max-height-err", max_height_err)):
        if value is not None and not value >= 0:
            raise InputError(f"{name} {value} must be >= 0")
    if heatmap:
        from ..samefile import refuse_overwrite

        refuse_overwrite([heatmap], [baked, reference, mask_from], "compared file")
    a = load_map(baked)
    b = load_map(reference)
    mask = mesh_mask(mask_from, a.size) if mask_from else None
    result = compare_maps(a, b, mask=mask, max_mean_deg=max_mean_deg,
                          max_p99_deg=max_p99_deg, max_height_err=max_height_err)
    st = result.stats
    if heatmap:
        st["heatmap"] = str(write_heatmap(heatmap, result))
    if as_json:
        echo_json({**st, "baked": str(baked), "reference": str(reference)})
    else:
        unit = "deg" if st["kind"] == "normal" else st["units"]
        limits = ", ".join(f"{k} <= {v:.4g}" for k, v in st["limits"].items())
        click.echo(f"{baked} vs {reference}: {st['map']} map, {st['texels']:,} texels")
        click.echo(f"  mean {st['mean']:.4g}  p99 {st['p99']:.4g}  max {st['max']:.4g} {unit}")
        click.echo(f"  {'ok' if result.ok else 'FAILED'}: limits {limits}")
        if heatmap:
            click.echo(f"  heat map: {st['heatmap']}")
    if not result.ok:
        raise BakeFailed(f"{baked}: differs from {reference}: " + "; ".join(st["failed"]))
