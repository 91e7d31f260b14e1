"""compare.py: read baked maps back as values and compare two of them.

A map file is decoded into what it means by `mapfile.read_map` (the encodings are
described there):

- normal maps: (H, W, 3) float32 vectors; rgb = n * 0.5 + 0.5 is undone where the
  file's ``bakecli:normal_encoding`` says so (maps without it: PNG encoded, EXR raw).
- height maps: (H, W) float32 object units; a PNG's codes in [0, 1] are mapped back
  through the range stored in its ``bakecli:height_range`` metadata.
- unit maps (opacity): (H, W) float32 values in [0, 1].
- scaled maps (position, curvature): (H, W[, 3]) float32 quantities in their recorded
  unit (object units; 1/object units).

The kind comes from the ``bakecli:map`` metadata (its map kind's codec family), else from
the channel count (3 or 4: normal, 1: height). Two maps are compared texel by texel over
a mask of covered texels: normal maps by the angle between the vectors (degrees), height,
unit and scaled maps by the absolute difference (object units, "unit interval", the
scaled map's unit; for a position, the distance between the points). The mask is the
low-poly's UV coverage when a mesh is given, else every texel that is not background in
either map (`MapFile.foreground`: the background is what the bake leaves where no UV
triangle lies, `mapfile.BACKGROUNDS`). A compared texel that is NaN or infinite in either
map fails the comparison; the figures are over the others.
What `bakecli info` shows of one map is `bakecli.info.describe_map`.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .mapfile import MapFile, read_map

log = logging.getLogger("bakecli")

#: Defaults of `bakecli check`: mean and 99th-percentile angle, degrees.
DEFAULT_MAX_MEAN_DEG = 0.5
DEFAULT_MAX_P99_DEG = 3.0
#: Without --max-height-err, heights may differ by this fraction of the reference's span
#: (1%: more than two 8-bit PNG codes).
DEFAULT_HEIGHT_FRACTION = 0.01
#: Heat map colours, error 0 -> 1 of the scale (viridis anchors: dark blue to yellow).
_HEAT_ANCHORS = np.array([
    [0.267, 0.005, 0.329], [0.229, 0.322, 0.546], [0.128, 0.567, 0.551],
    [0.369, 0.789, 0.383], [0.993, 0.906, 0.144],
], np.float32)


@dataclass
class Comparison:
    """The per-texel difference of two maps and its figures.

    error : (H, W) float32, degrees (normal maps) or object units (height maps); 0
        outside `mask`.
    mask : (H, W) bool, the texels compared.
    stats : kind, units, texels, mean, p99, max (over the compared texels both maps hold
        finite values at; None when none does), nonfinite (texels holding a NaN or an
        infinity: "baked", "reference", and "compared" of either), limits, failed (list
        of reasons: a compared non-finite texel is one) and ok.
    """

    error: np.ndarray
    mask: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return bool(self.stats.get("ok"))


def load_map(path: str | os.PathLike, work_per_texel: int = 0) -> MapFile:
    """Read a map file with `mapfile.read_map` (its metadata decides the encoding), with a
    warning for an 8/16-bit height map that carries no range (its heights are codes in
    [0, 1], so a difference is in codes, not object units). `work_per_texel`: bytes a
    texel the caller needs beyond the map (`read_map`: a map that would not fit in
    memory is refused before it is decoded). Raises `InputError`."""
    m = read_map(path, work_per_texel=work_per_texel)
    if m.kind == "height" and m.units != "object":
        log.warning("%s: no bakecli:height_range metadata; heights read as codes in "
                    "[0, 1]", path)
    return m


def angle_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors (..., 3), degrees, float32: atan2(|a x b|, a . b), which is
    accurate near 0 (arccos of a dot product is not) and needs no normalisation. Works
    in bands of about a million vectors, so an 8K map's float64 temporaries stay small.
    NaN where either vector holds a NaN or an infinity."""
    a = np.asarray(a)
    b = np.asarray(b)
    shape = np.broadcast_shapes(a.shape, b.shape)[:-1]
    a = np.broadcast_to(a, shape + (3,)).reshape(-1, 3)
    b = np.broadcast_to(b, shape + (3,)).reshape(-1, 3)
    out = np.empty(len(a), np.float32)
    step = 1 << 20
    with np.errstate(invalid="ignore"):
        for i in range(0, len(a), step):
            x = a[i: i + step].astype(np.float64)
            y = b[i: i + step].astype(np.float64)
            cross = np.linalg.norm(np.cross(x, y), axis=-1)
            dot = np.einsum("...i,...i->...", x, y)
            out[i: i + step] = np.degrees(np.arctan2(cross, dot))
    return out.reshape(shape)


#: Bytes a texel `check` needs beyond the two decoded maps: the per-texel error, masks,
#: the compared texels' float64 figures and their sorted copy, the heat map's colours
#: (refused before decoding when they would not fit: `mapfile.read_map`).
COMPARE_BYTES_PER_TEXEL = 24


def nonfinite_texels(m: MapFile) -> np.ndarray:
    """(H, W) bool: texels of `m` holding a NaN or an infinity (in any component)."""
    bad = ~np.isfinite(m.values)
    return bad.any(axis=-1) if m.values.ndim == 3 else bad


def mesh_mask(mesh_path: str | os.PathLike, size: tuple[int, int],
              tile: int | None = None) -> np.ndarray:
    """(H, W) bool: texels covered by the UV triangles of the mesh at `mesh_path` (UVs
    outside [0, 1] wrapped); of UDIM tile `tile`, when given: its faces' UVs less the
    tile's offset, clipped at its borders (udim.py)."""
    from .mesh.meshio import load_mesh
    from .rasterize import coverage_mask

    mesh = load_mesh(mesh_path, role="mask mesh")
    if mesh.uvs is None:
        raise InputError("mesh has no UVs to take the covered texels from", mesh_path)
    if tile is None:
        return coverage_mask(mesh.uvs[mesh.faces], size)
    from .udim import tile_offset

    return coverage_mask(mesh.uvs[mesh.faces] - np.asarray(tile_offset(tile), float), size,
                         wrap=False)


def half_step(m, mask: np.ndarray) -> float:
    """One step of half-float precision at the largest |value| of float map `m` over
    `mask` (2^-10 of it: a half's spacing below the next power of two) when every such
    value is a half (the file was stored as half), else 0."""
    if not m.is_float:
        return 0.0
    v = m.values[mask]
    v = v[np.isfinite(v)]
    if v.size == 0 or not np.array_equal(v, v.astype(np.float16).astype(v.dtype)):
        return 0.0
    return float(np.abs(v).max()) * 2.0 ** -10


def compare_maps(
    baked: MapFile,
    reference: MapFile,
    *,
    mask: np.ndarray | None = None,
    max_mean_deg: float = DEFAULT_MAX_MEAN_DEG,
    max_p99_deg: float = DEFAULT_MAX_P99_DEG,
    max_height_err: float | None = None,
) -> Comparison:
    """Compare `baked` with `reference` over `mask` (default: foreground of either).

    Normal maps pass when the mean angle <= `max_mean_deg` and the 99th percentile <=
    `max_p99_deg`. Height, unit and scaled maps pass when the 99th percentile of
    |difference| (a position's: the distance) <= `max_height_err` (object units, the
    unit interval's, or the scaled map's unit; default: 1% of the reference's span over
    the mask, its widest channel's for a position, and never less than one step of a
    half-float map among the two, `half_step`: a flat or one-colour map has no span,
    and a half map, such as a colour map's EXR default, cannot hold a float map's
    values closer than that).
    Raises `InputError` for maps of different sizes, kinds or conventions.
    """
    if baked.size != reference.size:
        raise InputError(f"size {baked.size[0]}x{baked.size[1]} differs from the reference's "
                         f"{reference.size[0]}x{reference.size[1]}", baked.path)
    if baked.kind != reference.kind:
        raise InputError(f"a {baked.kind} map cannot be compared with a {reference.kind} map "
                         f"({reference.path})", baked.path)
    for key in ("bakecli:map", "bakecli:convention"):
        a, b = baked.meta.get(key), reference.meta.get(key)
        if a and b and a != b:
            raise InputError(f"{key.split(':')[1]} {a!r} differs from the reference's {b!r} "
                             f"({reference.path})", baked.path)
    if mask is None:
        mask = baked.foreground() | reference.foreground()
    elif mask.shape != baked.values.shape[:2]:
        raise InputError(f"mask of {mask.shape[1]}x{mask.shape[0]} texels does not match the "
                         f"maps' {baked.size[0]}x{baked.size[1]}", baked.path)
    if not mask.any():
        raise InputError("no covered texel to compare (both maps are background, or the "
                         "mesh's UVs cover nothing)", baked.path)

    bad_a, bad_b = nonfinite_texels(baked), nonfinite_texels(reference)
    bad = mask & (bad_a | bad_b)  # compared texels where either map is NaN or inf
    good = mask & ~bad
    if baked.kind == "normal":
        err = angle_error(baked.values, reference.values)
        units = "degrees"
    elif baked.kind == "color":  # the largest channel difference, linear RGB
        with np.errstate(invalid="ignore", over="ignore"):
            err = np.abs(baked.values - reference.values).max(axis=-1).astype(np.float32)
        units = "linear RGB"
    else:  # heights (object units), unit maps (values in [0, 1]), scaled quantities
        with np.errstate(invalid="ignore", over="ignore"):
            diff = baked.values - reference.values
            # a vector (a position): the distance between the two
            err = (np.linalg.norm(diff, axis=-1) if diff.ndim == 3 else np.abs(diff)
                   ).astype(np.float32)
        del diff
        units = {"height": "object units", "unit": "unit interval"}.get(
            baked.kind, reference.units)
    err[bad] = np.inf  # not a difference: the heat map marks them (`heat_colors`)
    err[~mask] = 0
    sel = err[good].astype(np.float64)
    stats: dict[str, Any] = {
        "kind": baked.kind,
        "map": baked.map_name or reference.map_name or baked.kind,
        "units": units,
        "size": list(baked.size),
        "texels": int(mask.sum()),
        # the figures are over the compared texels both maps hold finite values at
        "mean": float(sel.mean()) if sel.size else None,
        "p99": float(np.percentile(sel, 99)) if sel.size else None,
        "max": float(sel.max()) if sel.size else None,
        "nonfinite": {"baked": int(bad_a.sum()), "reference": int(bad_b.sum()),
                      "compared": int(bad.sum())},
    }
    del sel
    failed = []
    if bad.any():
        failed.append(f"{int(bad.sum()):,} compared texels are NaN or infinite (baked "
                      f"{int((mask & bad_a).sum()):,}, reference "
                      f"{int((mask & bad_b).sum()):,})")
    if baked.kind == "normal":
        stats["limits"] = {"mean": float(max_mean_deg), "p99": float(max_p99_deg)}
    else:
        if max_height_err is None:
            ref = reference.values[mask & ~bad_b]  # (n,) or (n, C)
            span = (ref.max(axis=0) - ref.min(axis=0)).max() if ref.size else 0.0
            max_height_err = max(DEFAULT_HEIGHT_FRACTION * float(span),
                                 half_step(baked, mask), half_step(reference, mask))
        stats["limits"] = {"p99": float(max_height_err)}
    for figure, limit in stats["limits"].items():
        if stats[figure] is not None and stats[figure] > limit:
            failed.append(f"{figure} {stats[figure]:.4g} > {limit:.4g} {units}")
    stats["failed"] = failed
    stats["ok"] = not failed
    return Comparison(err, mask, stats)


def compare_tile_sets(baked: dict[int, MapFile], reference: dict[int, MapFile], *,
                      masks: dict[int, np.ndarray] | None = None,
                      max_mean_deg: float = DEFAULT_MAX_MEAN_DEG,
                      max_p99_deg: float = DEFAULT_MAX_P99_DEG,
                      max_height_err: float | None = None
                      ) -> tuple[dict[int, Comparison], Comparison]:
    """Compare two UDIM sets (tile number -> map, the same tiles) tile by tile and
    overall. The overall figures are over every tile's compared texels together (its
    default height limit 1% of the whole reference's span, as a range is chosen over
    the whole asset); each tile is held to the overall limits. The overall comparison
    fails when any tile does. Raises `InputError` as `compare_maps` does."""
    tiles = sorted(baked)

    def joined(maps: dict[int, MapFile]) -> MapFile:
        first = maps[tiles[0]]
        rows = [maps[n].values.reshape((1, -1) + maps[n].values.shape[2:]) for n in tiles]
        return replace(first, values=np.concatenate(rows, axis=1))

    for n in tiles:  # sizes, kinds and conventions named per tile
        if baked[n].size != reference[n].size or baked[n].kind != reference[n].kind:
            compare_maps(baked[n], reference[n])
    mask = None if masks is None else np.concatenate(
        [masks[n].reshape(1, -1) for n in tiles], axis=1)
    overall = compare_maps(joined(baked), joined(reference), mask=mask,
                           max_mean_deg=max_mean_deg, max_p99_deg=max_p99_deg,
                           max_height_err=max_height_err)
    limit = overall.stats["limits"]
    per_tile = {}
    for n in tiles:
        try:
            per_tile[n] = compare_maps(
                baked[n], reference[n], mask=None if masks is None else masks[n],
                max_mean_deg=limit.get("mean", max_mean_deg),
                max_p99_deg=limit.get("p99", max_p99_deg),
                max_height_err=limit["p99"] if baked[n].kind != "normal" else None)
        except InputError as exc:  # a tile with nothing to compare: others may have
            if "no covered texel" not in str(exc):
                raise
    failed = [f"tile {n}: {reason}" for n, c in per_tile.items() for reason in
              c.stats["failed"]]
    overall.stats["failed"] = overall.stats["failed"] + failed
    overall.stats["ok"] = not overall.stats["failed"]
    overall.stats["size"] = None
    return per_tile, overall


#: The heat map's colour of a compared texel where either map is NaN or infinite.
NONFINITE_COLOR = (1.0, 0.0, 1.0)


def heat_colors(error: np.ndarray, mask: np.ndarray, scale: float, *,
                dtype: type = np.uint8) -> np.ndarray:
    """(H, W, 3) heat map, uint8 codes (or `dtype` float32 values in [0, 1]): error 0 ->
    dark blue ... `scale` and above -> yellow (viridis); texels outside `mask` are
    black, an error that is not finite (either map NaN or inf there) magenta."""
    with np.errstate(invalid="ignore"):
        t = np.clip(error / max(float(scale), 1e-30), 0.0, 1.0) * (len(_HEAT_ANCHORS) - 1)
    stops = np.arange(len(_HEAT_ANCHORS), dtype=np.float32)
    as_float = np.dtype(dtype).kind == "f"
    out = np.empty(error.shape + (3,), np.float32 if as_float else np.uint8)
    top = 1.0 if as_float else 255
    for c in range(3):  # one float64 channel at a time
        value = np.interp(t, stops, _HEAT_ANCHORS[:, c])
        out[..., c] = value if as_float else np.rint(value * 255)
    out[~np.isfinite(error)] = np.asarray(NONFINITE_COLOR) * top
    out[~mask] = 0
    return out


#: The file types a heat map can be written as (8-bit codes; an EXR holds float32
#: colours in [0, 1], the same colours).
HEATMAP_EXTENSIONS = (".png", ".exr", ".tif", ".tiff")


def check_heatmap_path(path: str | os.PathLike) -> None:
    """Refuse a --heatmap name whose type is not one of `HEATMAP_EXTENSIONS` (a usage
    error, exit 2, before anything is read)."""
    if Path(path).suffix.lower() not in HEATMAP_EXTENSIONS:
        raise InputError(f"--heatmap {path}: a heat map is written as "
                         f"{', '.join(e.lstrip('.') for e in HEATMAP_EXTENSIONS)} (by "
                         "its name's extension)")


def write_heatmap(path: str | os.PathLike, comparison: Comparison) -> Path:
    """Write the comparison's heat map (atomically): 8-bit codes, or float32 colours in
    an EXR. The colour scale tops out at the p99 limit, so yellow means "at or over the
    limit"; the scale is in the metadata."""
    from .imagefile import write_image

    check_heatmap_path(path)
    scale = comparison.stats["limits"]["p99"] or comparison.stats["max"] or 1.0
    if not np.isfinite(scale):
        scale = comparison.stats["max"] or 1.0
    exr = Path(path).suffix.lower() == ".exr"
    pixels = heat_colors(comparison.error, comparison.mask, scale,
                         dtype=np.float32 if exr else np.uint8)
    meta = {"bakecli:map": "heatmap", "bakecli:heat_scale": json.dumps(
        [0.0, scale]), "bakecli:heat_units": comparison.stats["units"]}
    return write_image(path, pixels, meta)
