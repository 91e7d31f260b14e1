"""tiles.py: the bake's tiles of texel rows, baked on a thread pool.

Each tile (`TileBaker`) rasterises its UV samples, then traces and shades them through
the tile stage's one entry (`Tracer.trace`: make the rays, cast them, shade the hits
into its rows of the accumulator's sums, accumulate.py), writes the maps made from
counts, and combines its rows (repairing cancelled object normals from its own raster).
Behind the entry two paths give the same maps bit for bit: the staged one (each stage
over the tile's arrays: raygen, raycast, shading; any hit rule, bake groups, the
--debug-rays codes and reach, the embreex fallback) and, for an ordinary bake, one
compiled pass that makes, traces and shades the rays packet by packet (tilepass.py,
without the arrays between the stages). The winding probe (winding.py) traces through
the same entry. Tiles run in parallel threads: Embree and the kernels release the GIL.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .accumulate import Accumulator, settle_cancelled
from .frames import LowFrames
from .hightextures import NO_TEXTURES, HighTextures
from .hitattrs import NO_ATTRIBUTES, HitAttributes
from .maps.kind import COUNTS
from .plan import BakePlan, Frame, Reach, Secondary, Tracing
from .rasterize import TriangleIndex, rasterize_tile, ray_order
from .raycast import RULES
from .raydebug import debug_codes


def queue_depth(threads: int, streaming: bool, rows_per_tile: int) -> int:
    """Tiles queued beyond the one awaited (`run_tiles`): four per thread, and for a
    streaming bake enough to keep the tiles a band or two ahead of its writer
    (mapstream.BAND_ROWS rows at a time)."""
    if not streaming:
        return 4 * threads
    from .mapstream import BAND_ROWS

    return max(4 * threads, -(-2 * BAND_ROWS // rows_per_tile))


def run_tiles(tile_fn: Callable[[tuple[int, int]], int], tiles: list[tuple[int, int]],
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


#: Bake ordinary tiles in one compiled pass (tilepass.py) where it applies; False forces
#: the staged path everywhere (tests compare the two).
FUSED_PASS = True


@dataclass(frozen=True)
class Tracer:
    """The tile stage's one tracing entry (`trace`): the rays of a rasterised tile's
    samples made, traced at the high-poly's scenes and shaded into sums. The bake's
    tiles (`TileBaker`) and the winding probe (winding.py) both trace through it.

    Two paths give the same sums and counts bit for bit: the staged one (each stage over
    the tile's arrays: any hit rule, bake groups, --debug-rays codes and reach, the
    embreex fallback) and, for an ordinary bake (`fused_pass_applies`), one compiled
    pass that makes, traces and shades the rays packet by packet (tilepass.py, without
    the arrays between the stages). `fused` says which; `make_tracer` chooses.

    frames : the low-poly's `frames.LowFrames`. scenes, face_scene : the high-poly's
    scenes and each low face's scene (`scenes.HighPoly`). high_normals : (F, 3, 3)
    per-corner high-poly normals (any (F, 3, 3) float32 array when nothing is shaded).
    secondary : the secondary rays (`plan.Secondary`, or None: none cast); occluders,
    face_normals : with them, the scene that occludes each bake group's samples and the
    high-poly's (F, 3) geometric normals (`scenes.HighPoly`). attributes : the
    high-poly's per-corner attributes interpolated at the hits (`hitattrs.HitAttributes`),
    summed into the `sums` of their kinds' `MapKind.sample_key`s. textures : the
    high-poly's colour texture and normal map read at the hits
    (`hightextures.HighTextures`).
    """

    frames: LowFrames
    scenes: list
    face_scene: np.ndarray
    high_normals: np.ndarray
    reach: Reach
    tracing: Tracing
    frame: Frame
    fused: bool
    secondary: Secondary | None = None
    occluders: list | None = None
    face_normals: np.ndarray | None = None
    attributes: HitAttributes = NO_ATTRIBUTES
    textures: HighTextures = NO_TEXTURES

    def trace(self, face_img: np.ndarray, bary_img: np.ndarray,
              sums: dict[str, np.ndarray], count: np.ndarray, covered: np.ndarray,
              texel_base: int = 0) -> dict:
        """Trace and shade every covered sample of one rasterised tile, in place.

        face_img (S, rows, W) int32 and bary_img (S, rows, W, 2) float32 as
        `rasterize.rasterize_tile` returns them; `sums` maps what a sample contributes
        (`maps.kind.SAMPLES`) to its flat (rows * W[, 3]) float32 sums; count (rows * W,)
        int32 hit samples and covered (rows * W,) bool are filled; texel_base is the
        tile's first texel in the whole map (row0 * W: it seeds the secondary rays'
        directions). Returns {"rays",
        "misses", "backfaces", "started_inside", "height_min", "height_max", "seconds"
        (stage -> seconds in this thread), "debug" ((rows * W,) uint8 --debug-rays codes
        or None), "reach" ((rows * W,) float32 mean ray reach of the covered texels, or
        None): the last two with --debug-rays only}."""
        attrs = self.attributes
        scratch = (attrs.tile_sums(len(count), sums)
                   if any(key in sums for key in attrs.slices) else None)
        if self.fused:
            res = self._trace_fused(face_img, bary_img, sums, count, covered, scratch)
        else:
            res = self._trace_staged(face_img, bary_img, sums, count, covered, texel_base,
                                     scratch)
        if scratch is not None:
            attrs.split_sums(scratch, sums)
        return res

    def _trace_fused(self, face_img, bary_img, sums, count, covered, scratch) -> dict:
        """Ray, trace and shade in one compiled pass (tilepass.py)."""
        from .tilepass import bake_tile

        t0 = time.perf_counter()
        res = bake_tile(face_img, bary_img, self.scenes[0], self.frames, self.reach.front,
                        self.reach.rear, self.high_normals, sums, count, covered,
                        per_vertex_bitangent=self.frame.bitangent == "per-vertex",
                        y_down=self.frame.y_down, rule=RULES[self.tracing.hit],
                        attr_table=self.attributes.table, attr_sums=scratch,
                        textures=self.textures)
        elapsed = time.perf_counter() - t0
        ray_s = res.pop("ray_seconds")
        # shading includes making the rays
        return {**res, "seconds": {"rays": ray_s, "shading": elapsed - ray_s},
                "debug": None, "reach": None}

    def _trace_staged(self, face_img, bary_img, sums, count, covered,
                      texel_base: int = 0, scratch: np.ndarray | None = None) -> dict:
        """Each stage over the whole tile's arrays (every hit rule and bake group), then
        the secondary rays from the hits where a map kind needs them."""
        from .raygen import make_rays
        from .shading import accumulate_samples

        tr, fr = self.tracing, self.frames
        n_s, n_rows, w = face_img.shape
        seconds: dict[str, float] = {}
        t0 = time.perf_counter()
        flat = face_img.reshape(-1)
        order = ray_order(n_s, n_rows, w)
        sidx = order[flat[order] >= 0]  # covered samples, in block order (coherent rays)
        face = flat[sidx]
        bary = bary_img.reshape(-1, 2)[sidx]
        n_tex = n_rows * w
        texel = sidx % n_tex  # samples are stored sample-major: (S, rows, W)
        t0 = _lap(seconds, "raster", t0)

        center = self.scenes[0].center
        origins, dirs, tmax, surface_t = make_rays(
            face, bary, fr.position, fr.ray_normal, fr.cage, self.reach.front,
            self.reach.rear, center)
        t0 = _lap(seconds, "raygen", t0)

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
            if tr.hit in RULES and not tr.ignore_backfaces:
                hits = scene.cast(origins[sel], dirs[sel], tmax[sel], centered=True,
                                  rule=tr.hit)
            else:
                hits = scene.cast_selected(
                    origins[sel], dirs[sel], tmax[sel], skip_backfaces=tr.ignore_backfaces,
                    nearest_to=surface_t[sel] if tr.hit == "nearest" else None,
                    centered=True)
            hit_face[sel], hit_t[sel], hit_u[sel], hit_v[sel], back[sel] = (
                hits.face, hits.t, hits.u, hits.v, hits.backface)
            started_inside += hits.started_inside
        t0 = _lap(seconds, "rays", t0)

        # shade the hits and sum them per texel; the division happens in finish_rows
        height = surface_t - hit_t
        accumulate_samples(
            texel, face, bary, hit_face, hit_u, hit_v, height, self.high_normals,
            fr.normal, fr.tangent, fr.sign, fr.bitangent, sums, count,
            per_vertex_bitangent=self.frame.bitangent == "per-vertex",
            y_down=self.frame.y_down, attr_table=self.attributes.table, attr_sums=scratch,
            textures=self.textures)
        covered[texel] = True
        ok = hit_face >= 0
        if self.secondary is not None and self.secondary.wanted:
            t0 = _lap(seconds, "shading", t0)
            self._cast_secondary(ok, sidx // n_tex, texel, face, bary, hit_face, hit_t,
                                 hit_u, hit_v, origins, dirs, sums, texel_base)
            t0 = _lap(seconds, "secondary", t0)
        n_hit = int(np.count_nonzero(ok))
        hit_heights = height[ok]
        res = {"rays": n, "misses": n - n_hit,
               "backfaces": int(np.count_nonzero(back & ok)),
               "started_inside": started_inside,
               "height_min": float(hit_heights.min()) if n_hit else math.inf,
               "height_max": float(hit_heights.max()) if n_hit else -math.inf,
               "seconds": seconds, "debug": None, "reach": None}
        if tr.debug_rays:
            res["debug"] = debug_codes(texel, ok, back, n_tex)
            res["reach"] = mean_reach(texel, tmax, n_tex)
        _lap(seconds, "shading", t0)
        return res


    def _cast_secondary(self, ok, sample, texel, face, bary, hit_face, hit_t, hit_u,
                        hit_v, origins, dirs, sums, texel_base) -> None:
        """The secondary rays of the tile's hit samples (secondary.py), added into the
        `sums` of the secondary samples (`maps.kind.SECONDARY`) the bake's kinds take."""
        from .maps.kind import SECONDARY
        from .secondary import shade_secondary

        wanted = {k: v for k, v in sums.items() if k in SECONDARY}
        if not wanted or not ok.any():
            return
        sel = np.flatnonzero(ok)
        hits = origins[sel] + hit_t[sel, None] * dirs[sel]
        group = (np.zeros(len(sel), np.int32) if len(self.occluders) == 1
                 else self.face_scene[face[sel]].astype(np.int32))
        # a group's scene can be empty (its parts' faces have no area): handle 0, nothing
        # occludes there (secondary.py skips its queries)
        handles = np.array([s.direct.handle if s.direct is not None else 0
                            for s in self.occluders], np.int64)
        sec = self.secondary
        shade_secondary(
            np.ascontiguousarray(hits, np.float32), texel[sel], sample[sel], face[sel],
            np.ascontiguousarray(bary[sel]), hit_face[sel], hit_u[sel], hit_v[sel], group,
            handles, texel_base, self.high_normals, self.face_normals, self.frames,
            wanted, rays=sec.rays, ao_distance=sec.ao_distance,
            thickness_distance=sec.thickness_distance, eps=self.occluders[0].eps,
            per_vertex_bitangent=self.frame.bitangent == "per-vertex",
            y_down=self.frame.y_down)


def make_tracer(frames: LowFrames, scenes: list, face_scene: np.ndarray,
                high_normals: np.ndarray, reach: Reach, tracing: Tracing,
                frame: Frame, secondary: Secondary | None = None,
                occluders: list | None = None,
                face_normals: np.ndarray | None = None,
                attributes: HitAttributes = NO_ATTRIBUTES,
                textures: HighTextures = NO_TEXTURES) -> Tracer:
    """The `Tracer` of a bake: the fused pass where it applies (and `FUSED_PASS`); with
    `secondary` rays wanted, the staged path, which casts them from its hit arrays."""
    wanted = secondary is not None and secondary.wanted
    return Tracer(frames, scenes, face_scene, high_normals, reach, tracing, frame,
                  FUSED_PASS and not wanted and fused_pass_applies(scenes, tracing),
                  secondary, occluders, face_normals, attributes, textures)


def mean_reach(texel: np.ndarray, tmax: np.ndarray, n_tex: int) -> np.ndarray:
    """(n_tex,) float32 mean of the rays' reach `tmax` (n,) per texel (`texel` (n,) each
    ray's), 0 where a texel has no ray: the --debug-rays ray-length map's values."""
    total = np.bincount(texel, tmax.astype(np.float64), minlength=n_tex)
    rays = np.bincount(texel, minlength=n_tex)
    return np.divide(total, rays, out=np.zeros(n_tex), where=rays > 0).astype(np.float32)


def _lap(seconds: dict[str, float], stage: str, t0: float) -> float:
    """Add the time since `t0` to `seconds[stage]`; returns now."""
    now = time.perf_counter()
    seconds[stage] = seconds.get(stage, 0.0) + now - t0
    return now


class TileBaker:
    """Bakes one tile of rows: rasterise, trace and shade (`Tracer.trace`), accumulate,
    combine; for a tile where object-space normals cancelled, repair them from its own
    raster (`accumulate.settle_cancelled`), before the tile is done (so before padding
    reads the rows)."""

    def __init__(self, index: TriangleIndex, offsets: np.ndarray, tracer: Tracer,
                 plan: BakePlan, acc: Accumulator) -> None:
        self.index, self.offsets, self.tracer = index, offsets, tracer
        self.width = plan.size[0]
        self.counted = [k.name for k in plan.kinds if k.sample == COUNTS]
        first = {}
        for k in plan.kinds:
            if k.sample != COUNTS:
                first.setdefault(k.sample_key, k.name)
        self.sharing = [k.name for k in plan.kinds
                        if k.sample != COUNTS and first[k.sample_key] != k.name]
        self.acc = acc
        self.repaired = acc.cancel_repaired()
        self.timings: dict[str, float] = {}
        self._lock = threading.Lock()

    @property
    def fused(self) -> bool:
        """The tiles run the fused pass (tilepass.py)."""
        return self.tracer.fused

    def _add(self, seconds: dict[str, float]) -> None:
        with self._lock:
            for stage, secs in seconds.items():
                self.timings[stage] = self.timings.get(stage, 0.0) + secs

    def __call__(self, tile: tuple[int, int]) -> int:
        """Bake and combine the tile's rows; returns how many cancelled object-space
        normals it repaired."""
        row0, row1 = tile
        acc, w = self.acc, self.width
        seconds: dict[str, float] = {}
        t0 = time.perf_counter()
        face_img, bary_img, overlaps = rasterize_tile(self.index, row0, row1, self.offsets)
        t0 = _lap(seconds, "raster", t0)
        n_tex = (row1 - row0) * w
        rows = slice(row0, row1)
        sums = self._tile_sums(rows, n_tex)
        count = np.zeros(n_tex, np.int32)
        covered = np.zeros(n_tex, bool)
        res = self.tracer.trace(face_img, bary_img, sums, count, covered, row0 * w)
        for stage, secs in res["seconds"].items():
            seconds[stage] = seconds.get(stage, 0.0) + secs
        t0 = time.perf_counter()
        self._share_sums(rows, sums)
        self._fill_counted(rows, count, face_img)
        acc.count[rows] = count.reshape(row1 - row0, w)
        acc.covered[rows] = covered.reshape(row1 - row0, w)
        if acc.debug is not None:
            acc.debug[rows] = res["debug"].reshape(row1 - row0, w)
            acc.reach[rows] = res["reach"].reshape(row1 - row0, w)
        with self._lock:
            acc.add_counts(res["rays"], res["misses"], res["backfaces"],
                           res["started_inside"], overlaps, res["height_min"],
                           res["height_max"])
        t0 = _lap(seconds, "scatter", t0)
        cancelled = acc.finish_rows(row0, row1)
        if cancelled:
            settle_cancelled(self.repaired, acc.hit, face_img, bary_img, self.tracer.frames,
                             self.tracer.reach, row0)
        _lap(seconds, "finish", t0)
        self._add(seconds)
        return cancelled

    def _tile_sums(self, rows: slice, n_tex: int) -> dict[str, np.ndarray]:
        """The tile's rows of the sums the shading kernels add samples into, by what each
        sample contributes (`MapKind.sample_key`), flat: (n_tex, 3) vectors or (n_tex,)
        values; every map's rows are written with zeros first (`_touch`). A kind whose
        sample another kind of the bake takes already is filled from that one's sums
        after tracing (`_share_sums`)."""
        sums = {}
        for name, s in self.acc.sums.items():
            block = s[rows]
            _touch(block)
            kind = self.acc.kinds[name]
            if kind.sample != COUNTS and kind.sample_key not in sums:
                sums[kind.sample_key] = (block.reshape(n_tex) if kind.channels == 1
                                         else block.reshape(n_tex, -1))
        return sums

    def _share_sums(self, rows: slice, sums: dict[str, np.ndarray]) -> None:
        """Copy the traced sums of a sample into the rows of every further kind that
        takes the same sample (the kernels sum each sample once)."""
        for name in self.sharing:
            key = self.acc.kinds[name].sample_key
            block = self.acc.sums[name][rows]
            block.reshape(sums[key].shape)[:] = sums[key]

    def _fill_counted(self, rows: slice, count: np.ndarray, face_img: np.ndarray) -> None:
        """Write the tile's rows of the maps made from counts (`MapKind.from_counts`):
        each texel's hit samples `count` (n_tex,) and the samples it cast, those of
        `face_img` (S, rows, W) that lie in a UV triangle; a texel that cast none holds
        the kind's background."""
        if not self.counted:
            return
        cast = np.count_nonzero(face_img >= 0, axis=0).reshape(-1)
        for name in self.counted:
            kind = self.acc.kinds[name]
            values = kind.from_counts(count, cast).reshape(len(cast), -1)
            values[cast == 0] = kind.background
            self.acc.sums[name][rows].reshape(len(cast), -1)[:] = values


def _touch(rows: np.ndarray) -> None:
    """Write zeros over a tile's rows of a map's sums (no tile has summed into them yet).

    The sums are zero-filled on demand (np.zeros, `mapstream.RowStore`): a page the
    kernels read before writing is mapped to the system's shared zero page, and the
    write after it is a copy-on-write fault that must flush the page from every core's
    TLB, stopping the other tile threads each time. Written first, each page is faulted
    in once, privately, with no flush: -0.4-0.5 s of system time and 0.3-0.4 s of shading
    in a 2048, 4-sample bake on 2 cores (bench pair, measured alternating)."""
    rows[...] = 0


def fused_pass_applies(scenes: list, tracing: Tracing) -> bool:
    """True when one compiled pass can bake the tiles (tilepass.py): one Embree scene
    traced directly, under the first or the front hit rule, back faces not skipped, no
    --debug-rays codes to record."""
    if len(scenes) != 1 or scenes[0].direct is None:
        return False
    from .embree import clock_available

    return (clock_available() and tracing.hit in RULES and not tracing.ignore_backfaces
            and not tracing.debug_rays)
