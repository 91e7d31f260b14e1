"""pipeline.py: `bake()`, the list of the bake's stages, each a call into its module.

 1. check memory and the output folder, load the meshes            inputs, atomic
 2. refuse outputs that would overwrite an input                   outnames
 3. unwrap the low-poly if it has no UVs (or when asked), check    uvs, udim
    its UVs; the UV tiles to bake (one set, or one per UDIM tile)
 4. the plan: every decision made once (reach in object units,     plan, frames
    map kinds, tiles, padding, threads, streaming, encoding); the
    low-poly's per-corner frames (positions, shading and ray
    normals, cage, MikkTSpace tangents)
 5. the high-poly's scenes, one per bake group, winding checked     scenes, winding,
    (built once: every UV tile's rays use them); its per-corner     hitattrs,
    attributes that hits interpolate (position, curvature, ...)     hightextures
    and its textures read at the hits (colour, normal map)
 6. per UV tile, its tiles of texel rows on a thread pool:         tiles (rasterize,
    rasterise the UV samples, make rays, cast them, shade the       raygen, raycast,
    hits, sum them into the texels and combine them (repairing      shading, tilepass),
    cancelled normals); a streaming bake pads and writes the        accumulate, output
    finished bands meanwhile
 7. pad the islands of the maps kept whole                          padding
 8. the figures (per UV tile, and the whole asset's), the           report, raydebug
    --debug-rays maps, the miss check
 9. write the maps (and the unwrapped low-poly, the tangents glb)   output

Data flows one way: no stage imports this module, and tools (preview, convert, batch)
may use the stages, never the reverse (tests/test_import_cycles.py).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .accumulate import Accumulator
from .atomic import check_output_folder
from .errors import BakeFailed
from .frames import low_frames, with_normals
from .hightextures import check_texture_inputs, high_textures
from .hitattrs import hit_attributes
from .inputs import check_memory, load_inputs
from .maps import KINDS
from .mesh.meshio import MeshArrays
from .outnames import bake_inputs, refuse_overwriting_inputs
from .output import (
    open_stream,
    output_batch,
    png_height_range,
    udim_metadata,
    write_debug_maps,
    write_maps,
    write_mesh_outputs,
)
from .padding import pad_maps, padding_groups
from .plan import BakePlan, make_plan, streamed_maps
from .rasterize import TriangleIndex, sample_offsets, uv_to_texel
from .report import (
    bake_stats,
    check_misses,
    record_files,
    record_timings,
    udim_stats,
    warn_rays,
)
from .result import BakeResult
from .settings import BakeSettings
from .tiles import TileBaker, Tracer, make_tracer, queue_depth, run_tiles
from .udim import UvTile, uv_tiles
from .uvs import check_uvs, unwrap_if_needed
from .winding import prepare_high

if TYPE_CHECKING:
    from .frames import LowFrames


def bake(
    low: str | os.PathLike | MeshArrays,
    high: str | os.PathLike | MeshArrays | list,
    settings: BakeSettings | None = None,
    *,
    out_dir: str | os.PathLike | None = None,
    progress: Callable[[int, int], None] | None = None,
    keep_maps: bool = True,
    **overrides: Any,
) -> BakeResult:
    """Bake maps of `high` onto the UVs of `low`.

    Parameters
    ----------
    low : low-poly file path or `MeshArrays`.
    high : high-poly path(s) or `MeshArrays` (a list combines several).
    settings : `BakeSettings`; keyword `overrides` replace fields of it.
    out_dir : when given, the maps are written there as ``<low stem>_<map>.<ext>``
        (and the unwrapped low-poly, if it was unwrapped); with ``udim=True`` one set per
        UDIM tile holding faces, ``<low stem>_<map>.<tile>.<ext>``, each tile baked from
        the one BVH build, the PNG height range chosen over every tile (udim.py; the
        result's `tiles` holds each tile's maps).
    progress : called as progress(tiles_done, tiles_total) from the main thread.
    keep_maps : False (with `out_dir`) streams the maps to their files as their rows are
        baked (mapstream.py), in bounded memory, and leaves them out of `maps` (the
        files are the same). Not with --debug-rays or --export-tangents, which need the
        whole maps, and not for a PNG height map without --height-range, whose range is
        known only at the end (kept in `maps` and written whole).
    """
    settings = (settings or BakeSettings()).replace(**overrides) if overrides else (
        settings or BakeSettings())
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    def lap(stage: str, t0: float) -> float:
        now = time.perf_counter()
        timings[stage] = timings.get(stage, 0.0) + now - t0
        return now

    # 1-2. cheap checks first, so a long load is not wasted: memory, the output folder
    streamed = streamed_maps(settings, streaming=out_dir is not None and not keep_maps)
    check_memory(settings, streamed)
    if out_dir is not None:
        check_output_folder(out_dir)
    t0 = time.perf_counter()
    low_mesh, high_mesh, cage_mesh = load_inputs(low, high, settings)
    inputs = bake_inputs(low_mesh, high_mesh, cage_mesh, settings)
    if out_dir is not None:
        refuse_overwriting_inputs(low_mesh, inputs, out_dir, settings)
    check_texture_inputs(high_mesh, [KINDS[name] for name in settings.maps], settings)
    t0 = lap("load", t0)

    # 3. UVs, and the UV tiles to bake (one set, or each UDIM tile's with --udim)
    low_mesh, unwrapped = unwrap_if_needed(low_mesh, cage_mesh, settings)
    t0 = lap("unwrap", t0)
    uv_report = check_uvs(low_mesh, settings.udim)
    uv_sets = uv_tiles(low_mesh, settings)
    if settings.udim:  # the tiles' outputs and memory, known now
        check_memory(settings, streamed, [t.size for t in uv_sets])
        if out_dir is not None:
            refuse_overwriting_inputs(low_mesh, inputs, out_dir, settings,
                                      [t.number for t in uv_sets])

    # 4. the plan (the reach resolved), the low-poly's frames
    plan = make_plan(settings, low_mesh.positions, streamed)
    low_mesh = with_normals(low_mesh)
    frames = low_frames(low_mesh, cage=cage_mesh, ray_normals=settings.ray_normals,
                        tangents=plan.needs_tangents or settings.export_tangents,
                        basis=plan.frame.tangent_basis, threads=settings.threads)
    t0 = lap("frames", t0)

    # 5. the high-poly's scenes (built once, for every UV tile), its attributes the hits
    # interpolate and its textures
    high_side = prepare_high(low_mesh, high_mesh, frames, plan)
    t0 = lap("bvh", t0)
    attributes = hit_attributes(high_side.mesh, plan.kinds, settings)
    textures = high_textures(high_side.mesh, high_side.normals, plan.kinds, settings)
    recorded = {**attributes.records, **textures.records}
    if attributes.channels or textures.records:
        t0 = lap("attributes", t0)

    # 6-8. each UV tile's maps, padded, and its figures: one set, or one per UDIM tile
    tracer = make_tracer(frames, high_side.scenes, high_side.face_scene, high_side.normals,
                         plan.reach, plan.tracing, plan.frame, plan.secondary,
                         high_side.occluders, high_side.face_normals, attributes,
                         textures)
    numbers = [t.number for t in uv_sets]
    plans = [plan.for_tile(t.size, t.padding) for t in uv_sets]
    progress_of = tiles_progress(progress, [len(p.tiles) for p in plans])
    figures = (uv_report, unwrapped, high_side.winding_reversed)
    baked: list[tuple[BakeResult, dict[str, Path]]] = []
    missed: BakeFailed | None = None
    try:
        with contextlib.ExitStack() as files:
            if out_dir is not None:
                output_batch(files, out_dir)
            for i, (tile, tile_plan) in enumerate(zip(uv_sets, plans, strict=True)):
                baked.append(_bake_uv_tile(tile, tile_plan, settings, low_mesh, frames,
                                           tracer, out_dir, progress_of(i), timings,
                                           numbers, figures, recorded))

            # 8. the whole asset's figures, the miss check
            result = _whole_result(baked, numbers, settings, low_mesh, frames, plan)
            stats = result.stats
            try:
                check_misses(result, high_side.mesh.path)
            except BakeFailed as exc:
                missed = exc
                raise
            warn_rays(stats, settings)  # a bake that failed on its misses has said so

            # 9. the files: all replace the earlier bake's together, or none do (the
            # streamed maps are in the batch already); the PNG height range is the
            # whole asset's, in every tile
            if out_dir is not None:
                t0 = time.perf_counter()
                png_range = png_height_range(result)
                tile_files = {}
                for (tile_result, streamed), tile in zip(baked, uv_sets, strict=True):
                    tile_result.files = write_maps(
                        tile_result, Path(out_dir), streamed, png_range=png_range,
                        tile=tile.number,
                        udim=udim_metadata(tile.number, tile.offset, numbers))
                    tile_files[tile.number] = tile_result.files
                result.files = [f for names in tile_files.values() for f in names]
                result.files += write_mesh_outputs(result, Path(out_dir), unwrapped)
                record_files(stats, result.files, png_range,
                             tile_files if result.tiles else None)
                t0 = lap("write", t0)
    except BakeFailed as exc:
        # the --debug-rays maps show where rays missed: written when the bake fails on
        # its misses, outside the batch the failure discarded
        if exc is missed and out_dir is not None and settings.debug_rays:
            written = [f for (tile_result, _), n in zip(baked, numbers, strict=True)
                       for f in write_debug_maps(tile_result, Path(out_dir), n)]
            raise BakeFailed(f"{exc}; see {written[0]}", exc.stats) from None
        raise
    record_timings(stats, timings, time.perf_counter() - t_start)
    result.inputs = inputs
    return result


def _bake_uv_tile(tile: UvTile, plan: BakePlan, settings: BakeSettings, low: MeshArrays,
                  frames: LowFrames, tracer: Tracer, out_dir: str | os.PathLike | None,
                  progress: Callable[[int, int], None] | None, timings: dict[str, float],
                  numbers: list[int | None], figures: tuple,
                  recorded: dict[str, dict]) -> tuple[BakeResult, dict[str, Path]]:
    """Stages 6-8 for one UV tile (`udim.UvTile`; the whole layout without --udim):
    rasterise its faces (moved by its offset into [0, 1]), bake the tiles of texel rows
    on the threads (a streaming bake pads and writes its bands meanwhile, into the
    bake's open batch), pad the maps kept whole, and make its figures (`figures`:
    the UV report, unwrapped, the winding reversed; `recorded`: what the kinds measured
    over the whole asset, `BakeResult.recorded`). Returns its `BakeResult` (without
    files) and the maps it streamed (name -> path). Adds its stages' seconds to
    `timings`."""
    uv = low.uvs[low.faces[tile.faces]] - np.asarray(tile.offset, np.float64)
    index = TriangleIndex(uv_to_texel(uv, plan.size), plan.size, faces=tile.faces,
                          wrap=tile.wraps)
    acc = Accumulator(plan.size, plan.kinds, plan.streamed, plan.tracing.debug_rays)
    tile_fn = TileBaker(index, sample_offsets(plan.samples), tracer, plan, acc)
    threads = plan.threads
    with contextlib.ExitStack() as files:  # its stream's files complete when it ends
        stream = open_stream(files, acc, low, out_dir, plan, tile.number,
                             udim_metadata(tile.number, tile.offset, numbers), recorded)

        def tile_done(rows: tuple[int, int], _repaired: int) -> None:
            # in row order, in this thread: pad and write what is complete
            if stream is not None:
                stream.rows_done(rows[1])

        t0 = time.perf_counter()
        run_tiles(tile_fn, plan.tiles, threads, progress, tile_done,
                  queue_depth(threads, stream is not None, plan.tile_rows))
        # CPU seconds spread over the threads
        add = {stage: secs / threads for stage, secs in tile_fn.timings.items()}
        add["tiles_wall"] = time.perf_counter() - t0

        # 7. padding of the maps kept whole (a streaming bake's ran during the tiles)
        t0 = time.perf_counter()
        maps = {name: s for name, s in acc.sums.items() if name not in plan.streamed}
        for arrays, mask in padding_groups(maps, acc.padding_sources(list(maps))):
            pad_maps(arrays, mask, plan.padding, plan.threads)
        add["padding"] = time.perf_counter() - t0
        if stream is not None:
            add["padding"] += stream.seconds["padding"]
            add["stream_write"] = stream.seconds["write"]
    for stage, secs in add.items():
        timings[stage] = timings.get(stage, 0.0) + secs

    # 8. its figures; a streaming --udim bake keeps no tile's coverage (only its figures),
    # so its memory does not grow with the tiles
    stats = bake_stats(plan, acc, *figures, tile=tile.number)
    covered, hit = acc.covered, acc.hit
    if tile.number is not None and plan.streamed:
        covered = hit = np.zeros((0, 0), bool)
    result = BakeResult(maps, covered, hit, stats, settings, low, frames=frames, plan=plan,
                        recorded=recorded)
    if plan.tracing.debug_rays:
        result.debug = {"rays": acc.debug, "ray-length": acc.reach}
    return result, (stream.paths if stream is not None else {})


def _whole_result(baked: list[tuple[BakeResult, dict[str, Path]]],
                  numbers: list[int | None], settings: BakeSettings, low: MeshArrays,
                  frames: LowFrames, plan: BakePlan) -> BakeResult:
    """What `bake` returns: the one set's result, or for a --udim bake one whose
    `tiles` are the tiles' results and whose figures are the whole set's
    (`report.udim_stats`)."""
    if numbers == [None]:
        return baked[0][0]
    tiles = {n: r for (r, _), n in zip(baked, numbers, strict=True)}
    empty = np.zeros((0, 0), bool)
    stats = udim_stats({n: r.stats for n, r in tiles.items()}, settings.size)
    return BakeResult({}, empty, empty, stats, settings, low, frames=frames, plan=plan,
                      tiles=tiles, recorded=baked[0][0].recorded)


def tiles_progress(progress: Callable[[int, int], None] | None, counts: list[int]
                   ) -> Callable[[int], Callable[[int, int], None] | None]:
    """progress_of(i) -> the progress callback of UV tile i's run of `counts[i]` tiles of
    rows: `progress` told (done, total) over every UV tile's rows together."""
    total = sum(counts)

    def progress_of(i: int) -> Callable[[int, int], None] | None:
        if progress is None:
            return None
        before = sum(counts[:i])
        return lambda done, _total: progress(before + done, total)

    return progress_of
