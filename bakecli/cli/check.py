"""check.py: `bakecli check BAKED REFERENCE`, compare two maps for CI (bakecli.compare).

Exit 0 when the difference is within the limits, 1 when it is not (after printing the
figures) or when a compared texel is NaN or infinite in either map, 2 when the maps
cannot be compared (unreadable, too large for the memory, different sizes or kinds).
The --json document is valid JSON whatever the data: a figure that is not finite (none
when no compared texel is finite) is null.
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
              help="Write a heat map of the per-texel difference, .png, .exr or .tif "
              "(yellow = at or over the p99 limit, black = not compared, magenta = NaN or "
              "inf in either map).")
@json_option
def command(baked, reference, max_mean_deg, max_p99_deg, max_height_err, mask_from,
            heatmap, as_json) -> None:
    """Compare BAKED with REFERENCE: normal maps by angle, height maps by value.

    BAKED and REFERENCE may be UDIM sets, paths holding <UDIM> (quote them): every tile
    is compared and the figures given per tile and overall (--heatmap then needs
    <UDIM> too).

    \b
    Example (CI):
      bakecli check out/crate_low_normal_tangent.exr ref/crate_low_normal_tangent.exr \\
          --max-mean-deg 0.5 --max-p99-deg 3 --mask-from crate_low.obj
    """
    from ..compare import (
        COMPARE_BYTES_PER_TEXEL,
        check_heatmap_path,
        compare_maps,
        load_map,
        mesh_mask,
        write_heatmap,
    )
    from ..errors import BakeFailed, InputError

    for name, value in (("--max-mean-deg", max_mean_deg), ("--max-p99-deg", max_p99_deg),
                        ("--max-height-err", max_height_err)):
        if value is not None and not value >= 0:
            raise InputError(f"{name} {value} must be >= 0")
    from ..udim import UDIM_TOKEN

    if UDIM_TOKEN in str(baked) or UDIM_TOKEN in str(reference):
        return _check_sets(baked, reference, mask_from, heatmap, as_json,
                           max_mean_deg=max_mean_deg, max_p99_deg=max_p99_deg,
                           max_height_err=max_height_err)
    if heatmap:
        from ..samefile import refuse_overwrite

        check_heatmap_path(heatmap)
        refuse_overwrite([heatmap], [baked, reference, mask_from], "compared file")
    # the first map is checked for room for both maps and the comparison; the second,
    # read once the first is in memory, for itself and the comparison
    a = load_map(baked, work_per_texel=COMPARE_BYTES_PER_TEXEL + 16)
    b = load_map(reference, work_per_texel=COMPARE_BYTES_PER_TEXEL)
    mask = mesh_mask(mask_from, a.size) if mask_from else None
    try:
        result = compare_maps(a, b, mask=mask, max_mean_deg=max_mean_deg,
                              max_p99_deg=max_p99_deg, max_height_err=max_height_err)
    except MemoryError:  # the estimate (COMPARE_BYTES_PER_TEXEL) fell short
        raise InputError(f"out of memory comparing two {a.size[0]}x{a.size[1]} maps",
                         baked) from None
    st = result.stats
    if heatmap:
        st["heatmap"] = str(write_heatmap(heatmap, result))
    if as_json:
        from ..info import finite_or_null

        echo_json(finite_or_null({**st, "baked": str(baked), "reference": str(reference)}))
    else:
        unit = "deg" if st["kind"] == "normal" else st["units"]
        limits = ", ".join(f"{k} <= {v:.4g}" for k, v in st["limits"].items())
        click.echo(f"{baked} vs {reference}: {st['map']} map, {st['texels']:,} texels")
        if st["mean"] is None:
            click.echo("  no compared texel is finite in both maps")
        else:
            click.echo(f"  mean {st['mean']:.4g}  p99 {st['p99']:.4g}  max {st['max']:.4g} "
                       f"{unit}")
        bad = st["nonfinite"]
        if bad["baked"] or bad["reference"]:
            click.echo(f"  NaN or inf texels: baked {bad['baked']:,}, reference "
                       f"{bad['reference']:,} ({bad['compared']:,} compared)")
        click.echo(f"  {'ok' if result.ok else 'FAILED'}: limits {limits}")
        if heatmap:
            click.echo(f"  heat map: {st['heatmap']}")
    if not result.ok:
        raise BakeFailed(f"{baked}: differs from {reference}: " + "; ".join(st["failed"]))


def _check_sets(baked: str, reference: str, mask_from: str | None, heatmap: str | None,
                as_json: bool, **limits: float | None) -> None:
    """`check` of two UDIM sets (`compare.compare_tile_sets`): the same tiles in both,
    the figures per tile and overall, a heat map per tile (--heatmap with <UDIM>)."""
    from ..compare import (
        COMPARE_BYTES_PER_TEXEL,
        check_heatmap_path,
        compare_tile_sets,
        load_map,
        mesh_mask,
        write_heatmap,
    )
    from ..errors import BakeFailed, InputError
    from ..udim import UDIM_TOKEN, expand_tile_set, same_tiles

    for path in (baked, reference) + ((heatmap,) if heatmap else ()):
        if UDIM_TOKEN not in str(path):
            raise InputError(f"compared with a UDIM set, this must be one too (a path "
                             f"holding {UDIM_TOKEN})", path)
    a_files, b_files = expand_tile_set(baked), expand_tile_set(reference)
    tiles = same_tiles(a_files, b_files, "BAKED", "REFERENCE", baked)
    heat = {n: str(heatmap).replace(UDIM_TOKEN, str(n)) for n in tiles} if heatmap else {}
    if heat:
        from ..samefile import refuse_overwrite

        for path in heat.values():
            check_heatmap_path(path)
        refuse_overwrite(list(heat.values()), [*a_files.values(), *b_files.values(),
                                               mask_from], "compared file")
    a = {n: load_map(p, work_per_texel=COMPARE_BYTES_PER_TEXEL + 16) for n, p in
         a_files.items()}
    b = {n: load_map(p, work_per_texel=COMPARE_BYTES_PER_TEXEL) for n, p in b_files.items()}
    masks = {n: mesh_mask(mask_from, a[n].size, n) for n in tiles} if mask_from else None
    per_tile, overall = compare_tile_sets(a, b, masks=masks, **limits)
    st = overall.stats
    st["udim"] = {"tiles": {str(n): c.stats for n, c in per_tile.items()}}
    for n, c in per_tile.items():
        if n in heat:
            c.stats["heatmap"] = str(write_heatmap(heat[n], c))
    if as_json:
        from ..info import finite_or_null

        echo_json(finite_or_null({**st, "baked": str(baked), "reference": str(reference)}))
    else:
        unit = "deg" if st["kind"] == "normal" else st["units"]
        click.echo(f"{baked} vs {reference}: {st['map']} map, UDIM tiles "
                   f"{', '.join(str(n) for n in tiles)}")
        for n, c in per_tile.items():
            t = c.stats
            figures = ("no finite texel" if t["mean"] is None else
                       f"mean {t['mean']:.4g}  p99 {t['p99']:.4g}  max {t['max']:.4g} {unit}")
            click.echo(f"  {n}: {t['texels']:,} texels, {figures}"
                       f"{'' if c.ok else '  FAILED'}")
        if st["mean"] is not None:
            click.echo(f"  overall: {st['texels']:,} texels, mean {st['mean']:.4g}  p99 "
                       f"{st['p99']:.4g}  max {st['max']:.4g} {unit}")
        limits_text = ", ".join(f"{k} <= {v:.4g}" for k, v in st["limits"].items())
        click.echo(f"  {'ok' if overall.ok else 'FAILED'}: limits {limits_text}")
    if not overall.ok:
        raise BakeFailed(f"{baked}: differs from {reference}: " + "; ".join(st["failed"]))
