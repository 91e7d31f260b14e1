"""pipeline.py: `bake()`, the stages in order, tile by tile.

1. load the low-poly (and cage) and the high-poly files           meshio
2. unwrap the low-poly if it has no UVs (or when asked)           unwrap
3. low-poly shading normals, ray normals, MikkTSpace frames       normals, tangents
4. match bake groups and build one Embree scene per group         groups, raycast
5. per tile of texel rows: rasterise the UV samples, make rays,
   cast them, shade the samples, average them into texels         rasterize, raycast,
                                                                  shading
6. pad the islands, write the maps                                padding, imagefile

Tiles run on a thread pool: Embree and the compiled kernels release the GIL. An ordinary
bake (one scene, first hit) does step 5 after rasterising in one compiled pass,
tilepass.py, which gives the staged path's maps bit for bit without its arrays.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import BakeFailed, InputError
from .groups import faces_of_parts, match_groups
from .mapfile import BACKGROUNDS
from .meshio import MeshArrays, combine, load_mesh, validate_mesh
from .normals import (
    face_corner_normals,
    faces_with_area,
    ray_normals,
    vertex_normals,
)
from .rasterize import TriangleIndex, rasterize_tile, ray_order, sample_offsets, uv_to_texel
from .raycast import RULES
from .settings import BakeSettings, available_cores, resolve_distance
from .system import address_space_left as _address_space_left
from .system import available_memory as _available_memory

log = logging.getLogger("bakecli")

#: Default ray distances as a fraction of the low-poly's bounding-box diagonal.
DEFAULT_FRONT_FRACTION = 0.02
DEFAULT_REAR_FRACTION = 0.02
#: Samples per tile: ~0.5 M keeps a tile's arrays (about 100 bytes a sample) in tens of MB.
TILE_SAMPLES = 1 << 19


@dataclass
class BakeResult:
    """What a bake produced.

    maps : map name -> (H, W, 3) float32 unit vectors or (H, W) float32 heights, padded,
        row 0 = top (v = 1).
    covered : (H, W) bool, texels with at least one sample inside a UV triangle.
    hit : (H, W) bool, covered texels where at least one ray hit the high-poly.
    stats : numbers for people and scripts (rays, misses, timings, distances, ...).
    files : paths written (maps, then the unwrapped low-poly if any).
    low : the low-poly as baked (with the UVs the maps belong to).
    debug : with --debug-rays, maps that are not normal/height maps (unpadded):
        "rays" (H, W) uint8 per-texel codes (see `_debug_codes`) and "ray-length"
        (H, W) float32, the mean reach of the texel's rays in object units (front + rear,
        or cage distance + rear); 0 where no UV covers the texel.
    """

    maps: dict[str, np.ndarray]
    covered: np.ndarray
    hit: np.ndarray
    stats: dict[str, Any]
    settings: BakeSettings
    low: MeshArrays
    files: list[str] = field(default_factory=list)
    debug: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class LowFrames:
    """Per-corner float32 arrays of the low-poly, (F, 3, C): what each sample interpolates."""

    position: np.ndarray
    normal: np.ndarray  # shading normal (tangent frame's N)
    ray_normal: np.ndarray  # direction rays are cast against (negated)
    cage: np.ndarray | None = None
    tangent: np.ndarray | None = None
    sign: np.ndarray | None = None  # (F, 3, 1)
    bitangent: np.ndarray | None = None  # per-vertex bitangent, sign * cross(N, T)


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

    streamed = _streamed_maps(settings) if out_dir is not None and not keep_maps else []
    # cheap checks first, so a long load is not wasted: memory, then the output folder
    _check_memory(settings, streamed)
    if out_dir is not None:
        from .imagefile import check_output_folder

        check_output_folder(out_dir)
    t0 = time.perf_counter()
    low_mesh = low if isinstance(low, MeshArrays) else load_mesh(low, role="low-poly")
    high_mesh = _load_high(high)
    cage_mesh = load_mesh(settings.cage, role="cage") if settings.cage else None
    for mesh, role in ((low_mesh, "low-poly"), (high_mesh, "high-poly")):
        if mesh.path == "":  # built in memory: give it the checks a file gets on load
            validate_mesh(mesh, role)
    if out_dir is not None:
        _refuse_overwriting_inputs(low_mesh, high_mesh, cage_mesh, out_dir, settings)
    t0 = lap("load", t0)

    low_mesh, unwrapped = _unwrap_if_needed(low_mesh, cage_mesh, settings)
    t0 = lap("unwrap", t0)

    uv_report = _check_uvs(low_mesh)
    diag = float(np.linalg.norm(np.ptp(low_mesh.positions, axis=0)))
    front = resolve_distance(settings.front, diag, DEFAULT_FRONT_FRACTION)
    rear = resolve_distance(settings.rear, diag, DEFAULT_REAR_FRACTION)
    if low_mesh.normals is None:
        # bake with smooth normals and keep them on the baked mesh (a copy: the caller's
        # mesh is not changed), so <low>_unwrapped.obj and convert use the same ones
        low_mesh = replace(low_mesh, normals=vertex_normals(
            low_mesh.positions, low_mesh.faces))
    frames = _low_frames(low_mesh, cage_mesh, settings)
    t0 = lap("frames", t0)

    scenes, face_scene = _build_scenes(low_mesh, high_mesh, settings)
    reversed_winding = False
    if settings.hit == "front" and _inside_out(low_mesh, frames, scenes, face_scene, front,
                                               rear, high_mesh.path):
        high_mesh = replace(high_mesh, faces=np.ascontiguousarray(high_mesh.faces[:, ::-1]))
        scenes, face_scene = _build_scenes(low_mesh, high_mesh, settings)
        reversed_winding = True
    high_normals = _high_corner_normals(high_mesh)
    t0 = lap("bvh", t0)

    w, h = settings.size
    offsets = sample_offsets(settings.samples)
    index = TriangleIndex(uv_to_texel(low_mesh.uvs[low_mesh.faces], settings.size),
                          settings.size)
    rows_per_tile = max(1, min(h, TILE_SAMPLES // max(1, w * settings.samples)))
    tiles = [(r, min(h, r + rows_per_tile)) for r in range(0, h, rows_per_tile)]
    acc = _Accumulator(settings, streamed)
    tile_fn = _TileBaker(index, offsets, frames, scenes, face_scene, high_normals,
                         front, rear, settings, acc)
    threads = settings.threads or available_cores()
    with contextlib.ExitStack() as files:
        stream = _open_stream(files, acc, streamed, low_mesh, out_dir, front, rear,
                              settings)

        def tile_done(tile: tuple[int, int], cancelled: int) -> None:
            # in row order, in this thread: settle the tile's cancelled object-space
            # normals (they are padding's sources), then pad and write what is complete
            if cancelled:
                _settle_cancelled(acc.sums["normal-object"], acc.hit, index, offsets,
                                  frames, front, rear, rows=tile)
            if stream is not None:
                stream.rows_done(tile[1])

        t0 = time.perf_counter()
        # a streaming bake keeps the tiles a band or two ahead of its writer
        ahead = 4 * threads if stream is None else max(
            4 * threads, -(-2 * _stream_band_rows() // rows_per_tile))
        _run_tiles(tile_fn, tiles, threads, progress, tile_done, ahead)
        t_tiles = time.perf_counter() - t0
        for stage, secs in tile_fn.timings.items():
            timings[stage] = secs / threads  # CPU seconds spread over the threads
        timings["tiles_wall"] = t_tiles

        t0 = time.perf_counter()
        from .padding import pad_maps

        maps = {name: s for name, s in acc.sums.items() if name not in streamed}
        pad_maps(list(maps.values()), acc.hit, settings.padding_texels, settings.threads)
        t0 = lap("padding", t0)
        if stream is not None:  # its padding and writing ran during the tiles
            timings["padding"] += stream.seconds["padding"]
            timings["stream_write"] = stream.seconds["write"]

        stats = _stats(settings, acc, front, rear, diag, uv_report, unwrapped)
        stats["high_winding_reversed"] = reversed_winding
        result = BakeResult(maps, acc.covered, acc.hit, stats, settings, low_mesh)
        if settings.debug_rays:
            result.debug = {"rays": acc.debug, "ray-length": _ray_lengths(
                index, offsets, frames, front, rear, acc.covered, settings)}
            stats["debug_rays"] = _debug_counts(acc.debug)
        try:
            _check_misses(result, high_mesh.path)
        except BakeFailed as exc:
            if out_dir is not None and result.debug:  # the debug maps show where rays missed
                from .output import write_debug_maps

                written = write_debug_maps(result, Path(out_dir))
                failed = BakeFailed(f"{exc}; see {written[0]}")
                failed.stats = stats
                raise failed from None
            raise
        _warn_rays(stats, settings)  # a bake that failed on its misses has said so already
        if out_dir is not None:
            from .imagefile import atomic_batch
            from .output import write_outputs

            # all maps replace the earlier bake's together, or none do (a streaming bake's
            # batch is open already: its maps are in it)
            with atomic_batch() if stream is None else contextlib.nullcontext():
                result.files = write_outputs(result, Path(out_dir), unwrapped,
                                             streamed=stream.paths if stream else None)
            t0 = lap("write", t0)
    stats["timings"] = {k: round(v, 4) for k, v in timings.items()}
    stats["seconds"] = round(time.perf_counter() - t_start, 4)
    return result


def _unwrap_if_needed(low: MeshArrays, cage: MeshArrays | None, settings: BakeSettings
                      ) -> tuple[MeshArrays, bool]:
    """The low-poly with UVs: its own, or xatlas's when it has none (or --unwrap always).
    Returns (mesh, unwrapped). Islands get half the edge padding between them."""
    if settings.unwrap == "always" or (settings.unwrap == "auto" and low.uvs is None):
        if cage is not None:
            raise InputError("--cage needs a low-poly with UVs: unwrapping would change its "
                             "topology", low.path or None)
        from .unwrap import unwrap

        return unwrap(low, resolution=max(settings.size),
                      padding=max(2, settings.padding_texels // 2)), True
    if low.uvs is None:
        raise InputError("low-poly has no UVs and --unwrap is never", low.path or None)
    return low, False


def _run_tiles(tile_fn: Callable[[tuple[int, int]], int], tiles: list[tuple[int, int]],
               threads: int, progress: Callable[[int, int], None] | None,
               done: Callable[[tuple[int, int], int], None] | None = None,
               ahead: int = 8) -> None:
    """Bake every tile, on `threads` threads (Embree and the kernels release the GIL).
    After each tile, in tile order and in the calling thread, `done(tile, what tile_fn
    returned)` runs and progress is reported; at most `ahead` tiles are queued beyond the
    one awaited, so a streaming bake's rows wait for its writer in bounded memory. On an
    error or an interrupt the tiles not yet started are cancelled."""

    def finished(i: int, value: int) -> None:
        if done:
            done(tiles[i], value)
        if progress:
            progress(i + 1, len(tiles))

    if threads == 1:
        for i, tile in enumerate(tiles):
            finished(i, tile_fn(tile))
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        futures: deque = deque()
        queued = 0
        try:
            for i in range(len(tiles)):
                while queued < len(tiles) and len(futures) <= ahead:
                    futures.append(pool.submit(tile_fn, tiles[queued]))
                    queued += 1
                finished(i, futures.popleft().result())
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _streamed_maps(settings: BakeSettings) -> list[str]:
    """The maps a bake with keep_maps=False streams to their files (mapstream.py): all,
    except with --debug-rays or --export-tangents (which use the whole maps), and except a
    PNG height map without --height-range (its codes need the whole bake's range)."""
    if settings.debug_rays or settings.extra.get("export_tangents"):
        return []
    return [name for name in settings.maps if not (
        name == "height" and settings.format == "png" and settings.height_range is None)]


@contextlib.contextmanager
def _created_folders_removed_on_error(folder: Path):
    """On an exception, remove the folders up to `folder` that did not exist on entry
    (a streaming bake creates its output folder when it opens its files, before it can
    fail on its misses; a failed bake leaves no folder behind). Only empty ones go."""
    from .imagefile import remove_temp_files
    from .interrupts import on_interrupt

    missing = []
    probe = folder
    while not probe.exists() and probe.parent != probe:
        missing.append(probe)
        probe = probe.parent

    def remove_missing() -> None:
        for path in missing:  # deepest first
            with contextlib.suppress(OSError):
                path.rmdir()

    def on_signal() -> None:  # a signal ends the process without unwinding this block
        remove_temp_files()
        remove_missing()

    forget = on_interrupt(on_signal)
    try:
        yield
    except BaseException:
        remove_missing()
        raise
    finally:
        forget()


def _stream_band_rows() -> int:
    """Rows a streaming bake pads and writes at a time (mapstream.BAND_ROWS)."""
    from .mapstream import BAND_ROWS

    return BAND_ROWS


def _open_stream(files: contextlib.ExitStack, acc: _Accumulator, streamed: list[str],
                 low: MeshArrays, out_dir, front: float, rear: float,
                 settings: BakeSettings):
    """The `mapstream.MapStream` of a streaming bake, inside an atomic batch entered on
    `files` (so its maps and the bake's other files are renamed into place together),
    or None when the bake streams no map."""
    if not streamed:
        return None
    from .imagefile import atomic_batch
    from .mapstream import MapStream
    from .output import map_encoder, map_path

    files.enter_context(_created_folders_removed_on_error(Path(out_dir)))
    files.enter_context(atomic_batch())
    paths = {name: map_path(low, Path(out_dir), settings, name) for name in streamed}
    return files.enter_context(MapStream(
        {name: acc.stores[name] for name in streamed}, acc.hit, settings.padding_texels,
        paths, map_encoder(settings, front, rear, settings.height_range),
        settings.exr_compression))


class _Accumulator:
    """Per-texel sums of the samples' values, filled tile by tile (disjoint rows), and
    averaged by each tile as it finishes (`finish_rows`). The maps in `streamed` live in
    `mapstream.RowStore`s (`stores`), whose rows a streaming bake gives back once
    written."""

    def __init__(self, settings: BakeSettings, streamed: list[str] = ()) -> None:
        w, h = settings.size
        self.settings = settings
        self.sums: dict[str, np.ndarray] = {}
        self.stores: dict = {}
        for name in settings.maps:
            shape = (h, w) if name == "height" else (h, w, 3)
            if name in streamed:
                from .mapstream import RowStore

                self.stores[name] = RowStore(shape)
                self.sums[name] = self.stores[name].array
            else:
                self.sums[name] = np.zeros(shape, np.float32)
        self.count = np.zeros((h, w), np.uint8)  # hit samples per texel (<= 16)
        self.covered = np.zeros((h, w), bool)
        self.hit = np.zeros((h, w), bool)  # count > 0, set by finish_rows
        self.debug = np.zeros((h, w), np.uint8) if settings.debug_rays else None
        self.rays = 0
        self.misses = 0
        self.backfaces = 0
        self.started_inside = 0
        self.overlaps = 0
        self.height_min = math.inf
        self.height_max = -math.inf

    def finish_rows(self, row0: int, row1: int) -> int:
        """Averages of the summed samples of rows [row0, row1), in place (no second copy
        of a map): normals renormalised after averaging, heights divided by their sample
        count; texels without a hit get their map's `mapfile.BACKGROUNDS` until padding
        reaches them. Returns how many object-space normals cancelled exactly (see
        `finish_averages` and `_settle_cancelled`). Runs in the tile's thread (the
        kernel releases the GIL)."""
        from .shading import finish_averages

        w = self.settings.size[0]
        count = self.count[row0:row1].reshape(-1)
        self.hit[row0:row1] = self.count[row0:row1] > 0
        cancelled = 0
        for name, s in self.sums.items():
            bg = BACKGROUNDS[name]
            n = finish_averages(s[row0:row1].reshape((row1 - row0) * w, -1), count,
                                normalise=name != "height",
                                background=bg if isinstance(bg, tuple) else (bg,))
            if name == "normal-object":
                cancelled = n
        return cancelled


#: Bake ordinary tiles in one compiled pass (tilepass.py) where it applies; False forces
#: the staged path everywhere (tests compare the two).
FUSED_PASS = True


class _TileBaker:
    """Bakes one tile of rows: rasterise, rays, cast, shade, accumulate.

    Two paths give the same maps bit for bit: the staged one (each stage over the tile's
    arrays: any hit rule, bake groups, debug maps, the embreex fallback) and, for an
    ordinary bake, one compiled pass that makes, traces and shades the rays packet by
    packet (tilepass.py, without the arrays between the stages).
    """

    def __init__(self, index, offsets, frames, scenes, face_scene, high_normals, front, rear,
                 settings, acc):
        self.index, self.offsets, self.frames = index, offsets, frames
        self.scenes, self.face_scene, self.high_normals = scenes, face_scene, high_normals
        self.front, self.rear, self.settings, self.acc = front, rear, settings, acc
        self.timings: dict[str, float] = {}
        import threading

        self._lock = threading.Lock()
        self.fused = FUSED_PASS and _fused_pass_applies(scenes, settings)

    def _lap(self, stage: str, t0: float) -> float:
        now = time.perf_counter()
        self._add(stage, now - t0)
        return now

    def _add(self, stage: str, seconds: float) -> None:
        with self._lock:
            self.timings[stage] = self.timings.get(stage, 0.0) + seconds

    def __call__(self, tile: tuple[int, int]) -> int:
        """Bake and average the tile's rows; returns `_Accumulator.finish_rows`'s count."""
        if self.fused:
            self._fused(tile)
        else:
            self._staged(tile)
        t0 = time.perf_counter()
        cancelled = self.acc.finish_rows(*tile)
        self._lap("finish", t0)
        return cancelled

    def _fused(self, tile: tuple[int, int]) -> None:
        """Rasterise, then ray, trace and shade in one compiled pass (tilepass.py)."""
        from .tilepass import bake_tile

        row0, row1 = tile
        st, acc = self.settings, self.acc
        w = st.size[0]
        t0 = time.perf_counter()
        face_img, bary_img, overlaps = rasterize_tile(self.index, row0, row1, self.offsets)
        t0 = self._lap("raster", t0)
        n_tex = (row1 - row0) * w
        rows = slice(row0, row1)
        sums = self._tile_sums(rows, n_tex)
        count = np.zeros(n_tex, np.int32)
        covered = np.zeros(n_tex, bool)
        res = bake_tile(face_img, bary_img, self.scenes[0], self.frames, self.front,
                        self.rear, self.high_normals, sums, count, covered,
                        per_vertex_bitangent=st.bitangent == "per-vertex", y_down=st.y_down,
                        rule=RULES[st.hit])
        elapsed = time.perf_counter() - t0
        self._add("rays", res["ray_seconds"])
        self._add("shading", elapsed - res["ray_seconds"])  # includes making the rays
        t0 = time.perf_counter()
        acc.count[rows] = count.reshape(row1 - row0, w)
        acc.covered[rows] = covered.reshape(row1 - row0, w)
        self._count(res["rays"], res["misses"], res["backfaces"], res["started_inside"],
                    overlaps, res["height_min"], res["height_max"])
        self._lap("scatter", t0)

    def _tile_sums(self, rows: slice, n_tex: int) -> dict[str, np.ndarray]:
        """The tile's rows of each map's sums, flat: (n_tex, 3) normals, (n_tex,) heights."""
        return {name: s[rows].reshape(n_tex, -1) if name != "height" else s[rows].reshape(
            n_tex) for name, s in self.acc.sums.items()}

    def _count(self, rays: int, misses: int, backfaces: int, started_inside: int,
               overlaps: int, height_min: float, height_max: float) -> None:
        """Add a tile's figures to the bake's."""
        acc = self.acc
        with self._lock:
            acc.rays += rays
            acc.misses += misses
            acc.backfaces += backfaces
            acc.started_inside += started_inside
            acc.overlaps += overlaps
            if rays > misses:
                acc.height_min = min(acc.height_min, height_min)
                acc.height_max = max(acc.height_max, height_max)

    def _staged(self, tile: tuple[int, int]) -> None:
        """Each stage over the whole tile's arrays (every hit rule and bake group)."""
        from .raygen import make_rays
        from .shading import accumulate_samples

        row0, row1 = tile
        st, fr, acc = self.settings, self.frames, self.acc
        w = st.size[0]
        t0 = time.perf_counter()
        face_img, bary_img, overlaps = rasterize_tile(self.index, row0, row1, self.offsets)
        flat = face_img.reshape(-1)
        order = ray_order(len(self.offsets), row1 - row0, w)
        sidx = order[flat[order] >= 0]  # covered samples, in block order (coherent rays)
        face = flat[sidx]
        bary = bary_img.reshape(-1, 2)[sidx]
        n_tex = (row1 - row0) * w
        texel = sidx % n_tex  # samples are stored sample-major: (S, rows, W)
        t0 = self._lap("raster", t0)

        center = self.scenes[0].center
        origins, dirs, tmax, surface_t = make_rays(
            face, bary, fr.position, fr.ray_normal, fr.cage, self.front, self.rear, center)
        t0 = self._lap("raygen", t0)

        n = len(face)
        hit_face = np.empty(n, np.int64)
        hit_t = np.empty(n, np.float32)
        hit_u = np.empty(n, np.float32)
        hit_v = np.empty(n, np.float32)
        back = np.empty(n, bool)
        if len(self.scenes) == 1:
            parts = [(self.scenes[0], slice(None))]
        else:  # bake groups: each sample's rays see only its group's high-poly parts
            groups = self.face_scene[face]
            parts = [(scene, np.flatnonzero(groups == g)) for g, scene in enumerate(self.scenes)]
        started_inside = 0
        for scene, sel in parts:
            if st.hit in RULES and not st.ignore_backfaces:
                hits = scene.cast(origins[sel], dirs[sel], tmax[sel], centered=True,
                                  rule=st.hit)
            else:
                hits = scene.cast_selected(
                    origins[sel], dirs[sel], tmax[sel], skip_backfaces=st.ignore_backfaces,
                    nearest_to=surface_t[sel] if st.hit == "nearest" else None,
                    centered=True)
            hit_face[sel], hit_t[sel], hit_u[sel], hit_v[sel], back[sel] = (
                hits.face, hits.t, hits.u, hits.v, hits.backface)
            started_inside += hits.started_inside
        t0 = self._lap("rays", t0)

        # shade the hits and sum them per texel; the division happens in finish()
        rows = slice(row0, row1)
        height = surface_t - hit_t
        sums = self._tile_sums(rows, n_tex)
        count = np.zeros(n_tex, np.int32)
        accumulate_samples(
            texel, face, bary, hit_face, hit_u, hit_v, height, self.high_normals,
            fr.normal, fr.tangent, fr.sign, fr.bitangent, sums, count,
            per_vertex_bitangent=st.bitangent == "per-vertex", y_down=st.y_down)
        t0 = self._lap("shading", t0)

        covered = np.zeros(n_tex, bool)
        covered[texel] = True
        acc.count[rows] = count.reshape(row1 - row0, w)
        acc.covered[rows] = covered.reshape(row1 - row0, w)
        ok = hit_face >= 0
        if acc.debug is not None:
            acc.debug[rows] = _debug_codes(texel, ok, back, n_tex).reshape(row1 - row0, w)
        n_hit = int(np.count_nonzero(ok))
        hit_heights = height[ok]
        self._count(n, n - n_hit, int(np.count_nonzero(back & ok)), started_inside, overlaps,
                    float(hit_heights.min()) if n_hit else math.inf,
                    float(hit_heights.max()) if n_hit else -math.inf)
        self._lap("scatter", t0)


def _fused_pass_applies(scenes: list, settings: BakeSettings) -> bool:
    """True when one compiled pass can bake the tiles (tilepass.py): one Embree scene
    traced directly, the first hit wins, back faces are not skipped or reported."""
    if len(scenes) != 1 or scenes[0].direct is None:
        return False
    from .embree import clock_available

    return (clock_available() and settings.hit in RULES and not settings.ignore_backfaces
            and not settings.debug_rays)


def _settle_cancelled(normals: np.ndarray, hit: np.ndarray, index: TriangleIndex,
                      offsets: np.ndarray, frames: LowFrames, front: float, rear: float,
                      rows: tuple[int, int] | None = None) -> int:
    """Give a unit normal to the object-space texels whose samples cancelled exactly.

    That takes coincident faces facing opposite ways, hit by a texel's rays in equal
    numbers: no direction is more right than the other. Such a texel gets the object
    space's "no detail" value, the low-poly's shading normal at its first covered
    sample, or, where that is zero (a fold of the low-poly), the direction back along
    that sample's ray. The texels are found by a scan of the map's `rows` (row0, row1;
    all rows when None), which runs only when `finish_averages` counted some there.
    Returns how many were set.
    """
    from .raygen import make_rays
    from .shading import interpolate, normalize_rows

    row0, row1 = rows or (0, len(hit))
    bad = hit[row0:row1] & ~np.any(normals[row0:row1] != 0.0, axis=2)
    for r in np.unique(np.nonzero(bad)[0]) + row0:
        cols = np.flatnonzero(bad[r - row0])
        face_img, bary_img, _ = rasterize_tile(index, int(r), int(r) + 1, offsets)
        covered = face_img[:, 0, cols] >= 0  # (S, n): every hit texel has one
        first = np.argmax(covered, axis=0)
        face = face_img[first, 0, cols]
        bary = bary_img[first, 0, cols]
        shading = normalize_rows(interpolate(frames.normal, face, bary))
        _, dirs, _, _ = make_rays(face, bary, frames.position, frames.ray_normal,
                                  frames.cage, front, rear, np.zeros(3))
        zero = ~np.any(shading != 0.0, axis=1)
        shading[zero] = -dirs[zero]
        normals[r, cols] = shading
    return int(bad.sum())


def _debug_codes(texel, ok, back, n_tex) -> np.ndarray:
    """Per texel: 0 = no UV, 1 = all rays hit, 2 = some missed, 3 = all missed, +4 when a
    hit was on a back face."""
    n_ok = np.bincount(texel[ok], minlength=n_tex)
    n_all = np.bincount(texel, minlength=n_tex)
    n_back = np.bincount(texel[ok & back], minlength=n_tex)
    code = np.zeros(n_tex, np.uint8)
    code[n_all > 0] = 2
    code[(n_all > 0) & (n_ok == n_all)] = 1
    code[(n_all > 0) & (n_ok == 0)] = 3
    code[n_back > 0] += 4
    return code


#: What each `_debug_codes` value means (for the JSON summary and the map's metadata).
DEBUG_CODES = {0: "no_uv", 1: "all_hit", 2: "some_missed", 3: "all_missed",
               5: "all_hit_backface", 6: "some_missed_backface"}


def _debug_counts(codes: np.ndarray) -> dict[str, int]:
    """Texels per debug code, by name (codes that do not occur are left out)."""
    n = np.bincount(codes.ravel(), minlength=8)
    return {name: int(n[c]) for c, name in DEBUG_CODES.items() if n[c]}


def _ray_lengths(index, offsets, frames, front, rear, covered, settings) -> np.ndarray:
    """(H, W) float32 mean reach of each covered texel's rays, object units (the ray runs
    from its origin to tmax): front + rear without a cage, |P - C| + rear with one (front +
    rear where the cage point coincides with the low-poly point, as the rays do)."""
    from .shading import interpolate

    w, h = settings.size
    out = np.zeros((h, w), np.float32)
    if frames.cage is None:
        out[covered] = front + rear
        return out
    rows = max(1, min(h, TILE_SAMPLES // max(1, w * len(offsets))))
    for row0 in range(0, h, rows):
        row1 = min(h, row0 + rows)
        face_img, bary_img, _ = rasterize_tile(index, row0, row1, offsets)
        flat = face_img.reshape(-1)
        sidx = np.flatnonzero(flat >= 0)
        face, bary = flat[sidx], bary_img.reshape(-1, 2)[sidx]
        n_tex = (row1 - row0) * w
        texel = sidx % n_tex  # samples are stored sample-major: (S, rows, W)
        d = interpolate(frames.position, face, bary) - interpolate(frames.cage, face, bary)
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        length = np.where(dist > 1e-12, dist, front) + rear
        total = np.bincount(texel, length, minlength=n_tex)
        count = np.bincount(texel, minlength=n_tex)
        out[row0:row1] = np.divide(total, count, out=np.zeros(n_tex),
                                   where=count > 0).reshape(row1 - row0, w)
    return out


def _load_high(high) -> MeshArrays:
    """The high-poly as one mesh: a `MeshArrays`, a path, or a list of either (combined;
    each file's parts keep their names)."""
    items = list(high) if isinstance(high, (list, tuple)) else [high]
    if not items:
        raise InputError("no high-poly mesh given")
    meshes = [h if isinstance(h, MeshArrays) else load_mesh(h, role="high-poly")
              for h in items]
    return meshes[0] if len(meshes) == 1 else combine(meshes, meshes[0].path)


def _refuse_overwriting_inputs(low, high, cage, out_dir, settings) -> None:
    """An output path equal to an input would destroy the input: refuse up front."""
    from .imagefile import check_name_lengths
    from .output import planned_outputs
    from .samefile import same_file

    inputs = [m.path for m in (low, high, cage) if m is not None and m.path]
    check_name_lengths(planned_outputs(low, Path(out_dir), settings))
    for path in planned_outputs(low, Path(out_dir), settings):
        if any(same_file(path, src) for src in inputs):
            raise InputError("output would overwrite this input; choose another -o folder",
                             path)


#: Memory a streamed bake's writers hold beyond the per-texel arrays (see _check_memory).
STREAM_RESERVE = 256 * 2**20


def _memory_needed(settings: BakeSettings, streamed: list[str]) -> int:
    """Bytes a bake needs, estimated: per-texel arrays of the maps kept whole (the maps
    in `streamed` hold a few bands of rows, counted with the tiles), an encoded copy of
    one map for writing, and a fixed part for tiles, BVH and interpreter."""
    w, h = settings.size
    per_texel = 2 + 4  # coverage/hit masks, counts, debug
    kept = [name for name in settings.maps if name not in streamed]
    for name in kept:
        per_texel += 4 if name == "height" else 12
    if kept:
        per_texel += max(per_texel // 2, 4)  # encoded copy for writing, one map at a time
    need = w * h * per_texel + 512 * 2**20  # + tiles, BVH and interpreter
    if streamed:
        # the band writers (OpenImageIO's EXR/PNG writers and their threads) and the rows
        # awaiting padding: at 8K this estimate was 0.9 GiB without it, the peak RSS 1.0-1.15
        need += STREAM_RESERVE
    return need


def _check_memory(settings: BakeSettings, streamed: list[str] = ()) -> None:
    """Fail up front when the map buffers alone would not fit in the machine's memory.
    The maps in `streamed` are written as they are baked: they hold a few bands of rows
    (mapstream.py), counted with the tiles.

    Raises `BakeFailed` (exit 1: the same bake can run on a bigger machine) with the
    estimate and the memory available, instead of being killed by the OOM killer halfway.
    """
    w, h = settings.size
    need = _memory_needed(settings, streamed)
    avail = _available_memory()
    if avail and need > avail:
        raise BakeFailed(
            f"a {w}x{h} bake of {', '.join(settings.maps)} needs about {need / 2**30:.1f} GiB "
            f"of memory; this machine has {avail / 2**30:.1f} GiB available"
        )
    # Under ulimit -v, address space runs out, not RSS: the libraries, the writers' threads
    # and their malloc arenas reserve it whether or not the maps stream. A streamed 4096 bake
    # under 1.4 GB passed the streamed estimate and aborted ("cannot allocate memory for
    # thread-local data"), so the limit is held to the estimate of maps kept whole.
    need = _memory_needed(settings, [])
    space = _address_space_left(settings.threads or available_cores())
    if space is not None and need > space:
        raise BakeFailed(
            f"a {w}x{h} bake of {', '.join(settings.maps)} needs about {need / 2**30:.1f} GiB "
            f"of memory; the address-space limit (ulimit -v) leaves {space / 2**30:.2f} GiB"
        )


def _check_uvs(low: MeshArrays) -> dict[str, float]:
    """How much of the UV layout lies outside [0, 1] (wrapped) and is degenerate."""
    uv = low.uvs[low.faces]
    outside = ((uv < -1e-6) | (uv > 1 + 1e-6)).any(axis=(1, 2))
    e1 = uv[:, 1] - uv[:, 0]
    e2 = uv[:, 2] - uv[:, 0]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    report = {"faces_outside_unit_square": int(outside.sum()),
              "faces_zero_uv_area": int((np.abs(area) < 1e-14).sum())}
    if outside.any():
        log.warning("%s: %d of %d faces have UVs outside [0, 1]; they wrap (repeat) into "
                    "the map", low.path or "low-poly", int(outside.sum()), len(low.faces))
    return report


def _low_frames(low: MeshArrays, cage: MeshArrays | None, settings: BakeSettings) -> LowFrames:
    """Per-corner low-poly arrays: positions, shading normals, ray normals, tangents."""
    from .frames import low_frames, shading_normals

    normals = shading_normals(low)
    ray_n = ray_normals(low.positions, low.uvs, normals, settings.ray_normals)
    f = low.faces
    frames = LowFrames(
        position=low.positions[f].astype(np.float32),
        normal=normals[f].astype(np.float32),
        ray_normal=ray_n[f].astype(np.float32),
    )
    if cage is not None:
        if cage.positions.shape != low.positions.shape or not np.array_equal(
                cage.faces, low.faces):
            raise InputError(
                f"cage must have the low-poly's topology ({len(low.positions)} vertices, "
                f"{len(low.faces)} faces in the same order); it has {len(cage.positions)} "
                f"vertices and {len(cage.faces)} faces", cage.path or None)
        frames.cage = cage.positions[f].astype(np.float32)
    if "normal-tangent" in settings.maps:
        # the MikkTSpace frames that `bakecli convert` and --export-tangents also use
        tf = low_frames(low, normals, basis=settings.tangent_basis)
        frames.tangent, frames.sign, frames.bitangent = tf.tangent, tf.sign, tf.bitangent
    return frames


def _build_scenes(low: MeshArrays, high: MeshArrays, settings: BakeSettings
                  ) -> tuple[list, np.ndarray]:
    """One Embree scene per bake group; (scenes, low face -> scene index). All scenes
    share one shift (the high-poly's bounding-box centre), so rays are made once."""
    from .raycast import HighScene, scene_center

    center = scene_center(high.positions)
    if settings.groups:
        groups = match_groups(low.part_names, high.part_names)
    else:
        groups = [(list(range(len(low.part_names))), list(range(len(high.part_names))))]
    face_scene = np.zeros(len(low.faces), np.int32)
    scenes = []
    # a high-poly face of exactly zero area (float64) has no surface and no normal to
    # bake; leave it out, or Embree's float32 copy of it could still be hit by rounding
    has_area = faces_with_area(high.positions, high.faces)
    for g, (low_parts, high_parts) in enumerate(groups):
        face_scene[faces_of_parts(low.face_part, low_parts)] = g
        hsel = np.flatnonzero(faces_of_parts(high.face_part, high_parts) & has_area)
        scenes.append(HighScene(high.positions, high.faces[hsel], face_ids=hsel,
                                center=center, quality=build_quality(settings, len(hsel))))
    if len(groups) > 1:
        log.info("bake groups: %d", len(groups))
    return scenes, face_scene


#: Texels per side of the map whose centre rays test the high-poly's winding.
WINDING_PROBE = 64
#: Above this fraction of probe hits on back faces the high-poly counts as inside-out.
INSIDE_OUT_FRACTION = 0.5


def _inside_out(low: MeshArrays, frames: LowFrames, scenes: list, face_scene: np.ndarray,
                front: float, rear: float, high_path: str = "") -> bool:
    """True (with a warning) when most of the high-poly's faces wind inward, as some
    exporters write them: of one ray per texel of a WINDING_PROBE-square map, traced
    under the front rule, more than INSIDE_OUT_FRACTION of those that hit found no front
    face in reach (they met a back face, passed it, and met no front face). Such a
    high-poly, baked as it is, would keep those back faces everywhere: with its winding
    reversed it bakes like an outward one. A back-facing layer with the real surface
    behind it is not inside-out (its rays go on to that surface), nor are a few inward
    faces (one flipped shell: the front rule keeps their first hits)."""
    from .raygen import make_rays

    size = (WINDING_PROBE, WINDING_PROBE)
    index = TriangleIndex(uv_to_texel(low.uvs[low.faces], size), size)
    face_img, bary_img, _ = rasterize_tile(index, 0, size[1], sample_offsets(1))
    flat = face_img.reshape(-1)
    sidx = np.flatnonzero(flat >= 0)
    face, bary = flat[sidx], bary_img.reshape(-1, 2)[sidx]
    origins, dirs, tmax, _ = make_rays(face, bary, frames.position, frames.ray_normal,
                                       frames.cage, front, rear, scenes[0].center)
    group = face_scene[face]
    hits = back = 0
    for g, scene in enumerate(scenes):
        sel = np.flatnonzero(group == g)
        h = scene.cast(origins[sel], dirs[sel], tmax[sel], centered=True, rule="front")
        hits += int(np.count_nonzero(h.face >= 0))
        back += int(np.count_nonzero(h.backface))
    if not hits or back <= INSIDE_OUT_FRACTION * hits:
        return False
    log.warning("%s: %.0f%% of probe rays find only back faces: the high-poly's faces "
                "wind inward (an inside-out export); baking it with the winding reversed "
                "(export it with outward normals to silence this)",
                high_path or "high-poly", 100 * back / hits)
    return True


#: Rays per high-poly triangle above which Embree's high-quality BVH build pays off.
HIGH_QUALITY_RAYS_PER_TRIANGLE = 16


def build_quality(settings: BakeSettings, n_triangles: int) -> str:
    """Embree build quality for a bake: "high" (a better tree, slower to build) when the
    bake casts many rays per triangle, else "medium". Rays are estimated as half the
    map's samples (a typical UV coverage)."""
    w, h = settings.size
    rays = 0.5 * w * h * settings.samples
    return "high" if rays >= HIGH_QUALITY_RAYS_PER_TRIANGLE * max(1, n_triangles) else "medium"


def _high_corner_normals(high: MeshArrays) -> np.ndarray:
    """(F, 3, 3) float32 high-poly normals per corner: the file's, else smooth ones, each
    facing its face's side (`normals.face_corner_normals`): a corner whose normal is zero
    (a vertex only degenerate or needle faces touch, or a zero normal in the file) or
    points behind its face (a fold of opposite faces) takes the face's geometric normal,
    so a ray that hits the face always bakes a unit normal."""
    return face_corner_normals(high.positions, high.faces,
                               vertex_normals(high.positions, high.faces, high.normals))


def _stats(settings, acc, front, rear, diag, uv_report, unwrapped) -> dict[str, Any]:
    """The bake's figures for people and --json: rays, misses, coverage, distances."""
    covered = int(acc.covered.sum())
    hit = int(acc.hit.sum())
    stats: dict[str, Any] = {
        "version": __version__,
        "size": list(settings.size),
        "samples": settings.samples,
        "rays": int(acc.rays),
        "rays_missed": int(acc.misses),
        "miss_fraction": (acc.misses / acc.rays) if acc.rays else 0.0,
        "backface_hits": int(acc.backfaces),
        "backface_fraction": (acc.backfaces / acc.rays) if acc.rays else 0.0,
        "rays_started_inside": int(acc.started_inside),
        "hit_rule": settings.hit,
        "texels_covered": covered,
        "texels_hit": hit,
        "texels_missed": covered - hit,
        "uv_overlap_fraction": (acc.overlaps / acc.rays) if acc.rays else 0.0,
        "front": front,
        "rear": rear,
        "bbox_diagonal": diag,
        "unwrapped": unwrapped,
        **uv_report,
    }
    if acc.height_min <= acc.height_max:
        stats["height_min"] = acc.height_min
        stats["height_max"] = acc.height_max
    if stats["uv_overlap_fraction"] > 0.001:
        log.warning("UV islands overlap: %.1f%% of covered samples lie in more than one "
                    "triangle", 100 * stats["uv_overlap_fraction"])
    return stats


#: Fraction of a bake's rays above which misses or back-face hits are warned about.
WARN_FRACTION = 0.001


def _warn_rays(stats: dict[str, Any], settings: BakeSettings) -> None:
    """Warn when more than WARN_FRACTION of the rays missed or baked a back face, with
    the fraction and what to do about it (the bake still succeeds: --max-miss decides
    failure)."""
    if stats["miss_fraction"] > WARN_FRACTION:
        # Along split normals (mesh, hybrid) the rays beside a hard edge run parallel to the
        # neighbouring face and past the high-poly: more reach does not bring those back.
        edges = ("" if settings.ray_normals == "averaged" or settings.cage else
                 f"; beside hard edges, rays along split normals (--ray-normals "
                 f"{settings.ray_normals}) pass the high-poly: --ray-normals averaged "
                 f"leaves no gap there")
        log.warning("%.2f%% of rays missed the high-poly (padding fills their texels from "
                    "their neighbours); give them more reach: larger --front/--rear (now "
                    "%.4g/%.4g object units) or a --cage%s", 100 * stats["miss_fraction"],
                    stats["front"], stats["rear"], edges)
    if stats["backface_fraction"] > WARN_FRACTION:
        if settings.hit == "first":
            remedy = ("rays that start inside the high-poly (closed lips or jaws, touching "
                      "parts, overlapping shells) meet its inside first; the default "
                      "--hit front goes on to the surface")
        else:
            remedy = ("those rays found no front face in reach: check that the high-poly's "
                      "faces wind outward there, or give the rays more --rear")
        log.warning("%.2f%% of rays baked a back face of the high-poly (normals pointing "
                    "into the surface); %s", 100 * stats["backface_fraction"], remedy)


def _check_misses(result: BakeResult, high_path: str = "") -> None:
    """Raise `BakeFailed` (exit 1) naming the low-poly file when no texel is covered or
    when the misses exceed --max-miss (or every ray missed)."""
    where = f"{result.low.path}: " if result.low.path else ""
    high = f" {high_path}" if high_path else ""
    st = result.stats
    limit = result.settings.max_miss
    frac = st["miss_fraction"]
    if st["rays"] == 0:
        raise BakeFailed(f"{where}no texel of the map is covered by the low-poly's UVs")
    if frac >= 1.0 or (limit is not None and frac > limit):
        pct = 100 * frac
        # a --max-miss 0 bake can fail on 8 rays of 126,390: say 0.0063%, not "0.0%"
        shown = f"{pct:.1f}" if pct >= 0.1 else f"{pct:.2g}"
        over = f", over --max-miss {limit:g}" if limit is not None and frac < 1.0 else ""
        err = BakeFailed(
            f"{where}{shown}% of rays missed the high-poly{high}{over} (front "
            f"{st['front']:.4g}, rear {st['rear']:.4g} object units); do the meshes overlap? "
            "Try larger --front/--rear (e.g. --front 5% --rear 5%) or a --cage"
        )
        err.stats = st
        raise err
