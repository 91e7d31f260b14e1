"""tiles.py: the bake's tiles of texel rows, baked on a thread pool.

Each tile rasterises its UV samples, makes their rays, casts them, shades the hits and
adds them into its rows of the accumulator (accumulate.py), then averages those rows.
Two paths give the same maps bit for bit: the staged one (each stage over the tile's
arrays: rasterize, raygen, raycast, shading; any hit rule, bake groups, debug codes, the
embreex fallback) and, for an ordinary bake, one compiled pass that makes, traces and
shades the rays packet by packet (tilepass.py, without the arrays between the stages).
Tiles run in parallel threads: Embree and the compiled kernels release the GIL.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .accumulate import Accumulator
from .frames import LowFrames
from .maps.kind import COUNTS
from .plan import BakePlan, Tracing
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


class TileBaker:
    """Bakes one tile of rows: rasterise, rays, cast, shade, accumulate.

    Two paths give the same maps bit for bit: the staged one (each stage over the tile's
    arrays: any hit rule, bake groups, debug maps, the embreex fallback) and, for an
    ordinary bake, one compiled pass that makes, traces and shades the rays packet by
    packet (tilepass.py, without the arrays between the stages).
    """

    def __init__(self, index: TriangleIndex, offsets: np.ndarray, frames: LowFrames,
                 scenes: list, face_scene: np.ndarray, high_normals: np.ndarray,
                 plan: BakePlan, acc: Accumulator) -> None:
        self.index, self.offsets, self.frames = index, offsets, frames
        self.scenes, self.face_scene, self.high_normals = scenes, face_scene, high_normals
        self.front, self.rear = plan.reach.front, plan.reach.rear
        self.tracing, self.frame, self.width = plan.tracing, plan.frame, plan.size[0]
        self.counted = [k.name for k in plan.kinds if k.sample == COUNTS]
        self.acc = acc
        self.timings: dict[str, float] = {}
        self._lock = threading.Lock()
        self.fused = FUSED_PASS and fused_pass_applies(scenes, plan.tracing)

    def _lap(self, stage: str, t0: float) -> float:
        now = time.perf_counter()
        self._add(stage, now - t0)
        return now

    def _add(self, stage: str, seconds: float) -> None:
        with self._lock:
            self.timings[stage] = self.timings.get(stage, 0.0) + seconds

    def __call__(self, tile: tuple[int, int]) -> int:
        """Bake and average the tile's rows; returns `Accumulator.finish_rows`'s count."""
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
        acc, w = self.acc, self.width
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
                        per_vertex_bitangent=self.frame.bitangent == "per-vertex",
                        y_down=self.frame.y_down, rule=RULES[self.tracing.hit])
        elapsed = time.perf_counter() - t0
        self._add("rays", res["ray_seconds"])
        self._add("shading", elapsed - res["ray_seconds"])  # includes making the rays
        t0 = time.perf_counter()
        self._fill_counted(rows, count, face_img)
        acc.count[rows] = count.reshape(row1 - row0, w)
        acc.covered[rows] = covered.reshape(row1 - row0, w)
        self._count(res["rays"], res["misses"], res["backfaces"], res["started_inside"],
                    overlaps, res["height_min"], res["height_max"])
        self._lap("scatter", t0)

    def _tile_sums(self, rows: slice, n_tex: int) -> dict[str, np.ndarray]:
        """The tile's rows of the sums the shading kernels add samples into, by what each
        sample contributes (`MapKind.sample`), flat: (n_tex, 3) vectors or (n_tex,)
        values; every map's rows are written with zeros first (`_touch`)."""
        sums = {}
        for name, s in self.acc.sums.items():
            block = s[rows]
            _touch(block)
            kind = self.acc.kinds[name]
            if kind.sample != COUNTS:
                sums[kind.sample] = (block.reshape(n_tex) if kind.channels == 1
                                     else block.reshape(n_tex, -1))
        return sums

    def _fill_counted(self, rows: slice, count: np.ndarray, face_img: np.ndarray) -> None:
        """Write the tile's rows of the maps made from counts (`MapKind.from_counts`):
        each texel's hit samples `count` (n_tex,) and the samples it cast, those of
        `face_img` (S, rows, W) that lie in a UV triangle."""
        if not self.counted:
            return
        cast = np.count_nonzero(face_img >= 0, axis=0).reshape(-1)
        for name in self.counted:
            block = self.acc.sums[name][rows]
            block.reshape(len(cast), -1)[:] = self.acc.kinds[name].from_counts(
                count, cast).reshape(len(cast), -1)

    def _count(self, *figures: float) -> None:
        """Add a tile's figures to the bake's (`Accumulator.add_counts`, same order)."""
        with self._lock:
            self.acc.add_counts(*figures)

    def _staged(self, tile: tuple[int, int]) -> None:
        """Each stage over the whole tile's arrays (every hit rule and bake group)."""
        from .raygen import make_rays
        from .shading import accumulate_samples

        row0, row1 = tile
        tr, fr, acc, w = self.tracing, self.frames, self.acc, self.width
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
        t0 = self._lap("rays", t0)

        # shade the hits and sum them per texel; the division happens in finish()
        rows = slice(row0, row1)
        height = surface_t - hit_t
        sums = self._tile_sums(rows, n_tex)
        count = np.zeros(n_tex, np.int32)
        accumulate_samples(
            texel, face, bary, hit_face, hit_u, hit_v, height, self.high_normals,
            fr.normal, fr.tangent, fr.sign, fr.bitangent, sums, count,
            per_vertex_bitangent=self.frame.bitangent == "per-vertex",
            y_down=self.frame.y_down)
        t0 = self._lap("shading", t0)
        self._fill_counted(rows, count, face_img)

        covered = np.zeros(n_tex, bool)
        covered[texel] = True
        acc.count[rows] = count.reshape(row1 - row0, w)
        acc.covered[rows] = covered.reshape(row1 - row0, w)
        ok = hit_face >= 0
        if acc.debug is not None:
            acc.debug[rows] = debug_codes(texel, ok, back, n_tex).reshape(row1 - row0, w)
        n_hit = int(np.count_nonzero(ok))
        hit_heights = height[ok]
        self._count(n, n - n_hit, int(np.count_nonzero(back & ok)), started_inside, overlaps,
                    float(hit_heights.min()) if n_hit else math.inf,
                    float(hit_heights.max()) if n_hit else -math.inf)
        self._lap("scatter", t0)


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
