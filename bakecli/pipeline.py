"""pipeline.py: `bake()`, the list of the bake's stages, each a call into its module.

 1. check memory and the output folder, load the meshes            inputs, atomic
 2. refuse outputs that would overwrite an input                   outnames
 3. unwrap the low-poly if it has no UVs (or when asked), check    uvs
    its UVs
 4. the plan: every decision made once (reach in object units,     plan, frames
    map kinds, tiles, padding, threads, streaming, encoding); the
    low-poly's per-corner frames (positions, shading and ray
    normals, cage, MikkTSpace tangents)
 5. the high-poly's scenes, one per bake group, winding checked;    scenes, winding,
    its per-corner attributes that hits interpolate (position,      hitattrs,
    curvature, ...) and its textures read at the hits (colour,      hightextures
    normal map)
 6. the tiles of texel rows on a thread pool: rasterise the UV      tiles (rasterize,
    samples, make rays, cast them, shade the hits, sum them into    raygen, raycast,
    the texels and combine them (repairing cancelled normals);      shading, tilepass),
    a streaming bake pads and writes the finished bands meanwhile   accumulate, output
 7. pad the islands of the maps kept whole                          padding
 8. the figures, the --debug-rays maps, the miss check              report, raydebug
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
from typing import Any

from .accumulate import Accumulator
from .atomic import atomic_batch, check_output_folder
from .errors import BakeFailed
from .frames import low_frames, with_normals
from .hightextures import check_texture_inputs, high_textures
from .hitattrs import hit_attributes
from .inputs import check_memory, load_inputs
from .maps import KINDS
from .mesh.meshio import MeshArrays
from .outnames import refuse_overwriting_inputs
from .output import open_stream, png_height_range, write_debug_maps, write_outputs
from .padding import pad_maps, padding_groups
from .plan import make_plan, streamed_maps
from .rasterize import TriangleIndex, sample_offsets, uv_to_texel
from .report import bake_stats, check_misses, record_files, record_timings, warn_rays
from .result import BakeResult
from .settings import BakeSettings
from .tiles import TileBaker, make_tracer, queue_depth, run_tiles
from .uvs import check_uvs, unwrap_if_needed
from .winding import prepare_high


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
        (and the unwrapped low-poly, if it was unwrapped).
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
    if out_dir is not None:
        refuse_overwriting_inputs(low_mesh, high_mesh, cage_mesh, out_dir, settings)
    check_texture_inputs(high_mesh, [KINDS[name] for name in settings.maps], settings)
    t0 = lap("load", t0)

    # 3. UVs
    low_mesh, unwrapped = unwrap_if_needed(low_mesh, cage_mesh, settings)
    t0 = lap("unwrap", t0)
    uv_report = check_uvs(low_mesh)

    # 4. the plan (the reach resolved), the low-poly's frames
    plan = make_plan(settings, low_mesh.positions, streamed)
    low_mesh = with_normals(low_mesh)
    frames = low_frames(low_mesh, cage=cage_mesh, ray_normals=settings.ray_normals,
                        tangents=plan.needs_tangents or settings.export_tangents,
                        basis=plan.frame.tangent_basis)
    t0 = lap("frames", t0)

    # 5. the high-poly's scenes, and its attributes the hits interpolate
    high_side = prepare_high(low_mesh, high_mesh, frames, plan)
    t0 = lap("bvh", t0)
    attributes = hit_attributes(high_side.mesh, plan.kinds, settings)
    textures = high_textures(high_side.mesh, high_side.normals, plan.kinds, settings)
    recorded = {**attributes.records, **textures.records}
    if attributes.channels or textures.records:
        t0 = lap("attributes", t0)

    # 6. the tiles
    offsets = sample_offsets(plan.samples)
    index = TriangleIndex(uv_to_texel(low_mesh.uvs[low_mesh.faces], plan.size), plan.size)
    acc = Accumulator(plan.size, plan.kinds, plan.streamed, plan.tracing.debug_rays)
    tracer = make_tracer(frames, high_side.scenes, high_side.face_scene, high_side.normals,
                         plan.reach, plan.tracing, plan.frame, plan.secondary,
                         high_side.occluders, high_side.face_normals, attributes,
                         textures)
    tile_fn = TileBaker(index, offsets, tracer, plan, acc)
    threads = plan.threads
    with contextlib.ExitStack() as files:
        stream = open_stream(files, acc, low_mesh, out_dir, plan, recorded)

        def tile_done(tile: tuple[int, int], _repaired: int) -> None:
            # in row order, in this thread: pad and write what is complete
            if stream is not None:
                stream.rows_done(tile[1])

        t0 = time.perf_counter()
        run_tiles(tile_fn, plan.tiles, threads, progress, tile_done,
                  queue_depth(threads, stream is not None, plan.tile_rows))
        t_tiles = time.perf_counter() - t0
        for stage, secs in tile_fn.timings.items():
            timings[stage] = secs / threads  # CPU seconds spread over the threads
        timings["tiles_wall"] = t_tiles

        # 7. padding of the maps kept whole (a streaming bake's ran during the tiles)
        t0 = time.perf_counter()
        maps = {name: s for name, s in acc.sums.items() if name not in plan.streamed}
        for arrays, mask in padding_groups(maps, acc.padding_sources(list(maps))):
            pad_maps(arrays, mask, plan.padding, plan.threads)
        t0 = lap("padding", t0)
        if stream is not None:
            timings["padding"] += stream.seconds["padding"]
            timings["stream_write"] = stream.seconds["write"]

        # 8. figures, debug maps, the miss check
        stats = bake_stats(plan, acc, uv_report, unwrapped, high_side.winding_reversed)
        result = BakeResult(maps, acc.covered, acc.hit, stats, settings, low_mesh,
                            frames=frames, plan=plan, recorded=recorded)
        if plan.tracing.debug_rays:
            result.debug = {"rays": acc.debug, "ray-length": acc.reach}
        try:
            check_misses(result, high_side.mesh.path)
        except BakeFailed as exc:
            if out_dir is not None and result.debug:  # the debug maps show where rays missed
                written = write_debug_maps(result, Path(out_dir))
                raise BakeFailed(f"{exc}; see {written[0]}", stats) from None
            raise
        warn_rays(stats, settings)  # a bake that failed on its misses has said so already

        # 9. the files: all replace the earlier bake's together, or none do (a streaming
        # bake's batch is open already: its maps are in it)
        if out_dir is not None:
            with atomic_batch() if stream is None else contextlib.nullcontext():
                result.files = write_outputs(result, Path(out_dir), unwrapped,
                                             streamed=stream.paths if stream else None)
            record_files(stats, result.files, png_height_range(result))
            t0 = lap("write", t0)
    record_timings(stats, timings, time.perf_counter() - t_start)
    return result
