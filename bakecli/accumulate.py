"""accumulate.py: the per-texel sums of a bake, their combined values, and the repair of
the object-space normals that cancelled.

Tiles of texel rows are disjoint, so each tile adds its samples' values into its own rows
of the sums (`Accumulator`) and combines them as it finishes (`Accumulator.finish_rows`),
as each map kind says (`MapKind.combine`): normals renormalised after summing, heights
divided by their sample count, values made from the counts left as the tile wrote them.
Where the samples of a hit texel cancel exactly (coincident faces facing opposite ways),
the object-space average has no direction: `settle_cancelled` gives it one from the
tile's own raster, in the tile's thread, before the tile is done (so before padding uses
the texel as a source).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .maps.kind import FINAL, FROM_COVERED, RENORMALISE, MapKind

if TYPE_CHECKING:
    from .frames import LowFrames
    from .mapstream import RowStore
    from .plan import Reach


class Accumulator:
    """Per-texel sums of the samples' values, filled tile by tile (disjoint rows), and
    combined by each tile as it finishes (`finish_rows`). The maps in `streamed` live in
    `mapstream.RowStore`s (`stores`), whose rows a streaming bake gives back once
    written.

    kinds : the map kinds, in the bake's order (`plan.BakePlan.kinds`).
    sums : map name -> (H, W, C) or (H, W) float32 sums (`MapKind.shape`), the texels'
        values once `finish_rows` has run over their rows.
    count : (H, W) uint8 hit samples per texel (<= 16); covered, hit : (H, W) bool.
    debug : (H, W) uint8 --debug-rays codes (raydebug.py), or None; reach : with them,
        (H, W) float32 mean reach of each covered texel's rays (object units), or None.
    rays, misses, backfaces, started_inside, overlaps : the bake's ray counts so far;
    height_min, height_max : the range of the heights of the hits (object units).
    """

    def __init__(self, size: tuple[int, int], kinds: tuple[MapKind, ...],
                 streamed: tuple[str, ...] = (), debug: bool = False) -> None:
        w, h = size
        self.kinds = {k.name: k for k in kinds}
        self.sums: dict[str, np.ndarray] = {}
        self.stores: dict[str, RowStore] = {}
        for kind in kinds:
            name, shape = kind.name, kind.shape(size)
            if name in streamed:
                from .mapstream import RowStore

                self.stores[name] = RowStore(shape)
                self.sums[name] = self.stores[name].array
            else:
                self.sums[name] = np.zeros(shape, np.float32)
        self.count = np.zeros((h, w), np.uint8)  # hit samples per texel (<= 16)
        self.covered = np.zeros((h, w), bool)
        self.hit = np.zeros((h, w), bool)  # count > 0, set by finish_rows
        self.debug = np.zeros((h, w), np.uint8) if debug else None
        self.reach = np.zeros((h, w), np.float32) if debug else None
        self.rays = 0
        self.misses = 0
        self.backfaces = 0
        self.started_inside = 0
        self.overlaps = 0
        self.height_min = math.inf
        self.height_max = -math.inf

    def add_counts(self, rays: int, misses: int, backfaces: int, started_inside: int,
                   overlaps: int, height_min: float, height_max: float) -> None:
        """Add a tile's figures to the bake's (the caller holds the tiles' lock)."""
        self.rays += rays
        self.misses += misses
        self.backfaces += backfaces
        self.started_inside += started_inside
        self.overlaps += overlaps
        if rays > misses:
            self.height_min = min(self.height_min, height_min)
            self.height_max = max(self.height_max, height_max)

    def finish_rows(self, row0: int, row1: int) -> int:
        """The texels' values from the summed samples of rows [row0, row1), in place (no
        second copy of a map), as each kind combines them (`MapKind.combine`): normals
        renormalised, heights divided by their sample count; texels without a hit get
        their kind's background until padding reaches them; `FINAL` kinds are left as the
        tile wrote them. Returns how many texels of a `repairs_cancelled` kind (object
        normals) cancelled exactly (see `shading.finish_averages` and
        `settle_cancelled`). Runs in the tile's thread (the kernel releases the GIL)."""
        from .shading import finish_averages

        w = self.count.shape[1]
        count = self.count[row0:row1].reshape(-1)
        self.hit[row0:row1] = self.count[row0:row1] > 0
        cancelled = 0
        for name, s in self.sums.items():
            kind = self.kinds[name]
            if kind.combine == FINAL:
                continue
            n = finish_averages(s[row0:row1].reshape((row1 - row0) * w, -1), count,
                                normalise=kind.combine == RENORMALISE,
                                background=kind.background)
            if kind.repairs_cancelled:
                cancelled = n
        return cancelled

    def padding_sources(self, names: list[str]) -> dict[str, np.ndarray]:
        """Map name -> the (H, W) bool mask of the texels padding fills that map from
        (`MapKind.padding_from`): `hit`, or `covered` for a kind whose misses are values."""
        return {name: self.covered if self.kinds[name].padding_from == FROM_COVERED
                else self.hit for name in names}

    def cancel_repaired(self) -> np.ndarray | None:
        """The sums `settle_cancelled` repairs (the `repairs_cancelled` kind's), or None."""
        for name, kind in self.kinds.items():
            if kind.repairs_cancelled:
                return self.sums[name]
        return None


def settle_cancelled(normals: np.ndarray, hit: np.ndarray, face_img: np.ndarray,
                     bary_img: np.ndarray, frames: LowFrames, reach: Reach, row0: int) -> int:
    """Give a unit normal to the object-space texels of a tile whose samples cancelled
    exactly, from the tile's own raster.

    That takes coincident faces facing opposite ways, hit by a texel's rays in equal
    numbers: no direction is more right than the other. Such a texel gets the object
    space's "no detail" value, the low-poly's shading normal at its first covered
    sample, or, where that is zero (a fold of the low-poly), the direction back along
    that sample's ray. normals (H, W, 3) the map's combined values, hit (H, W) bool;
    face_img (S, rows, W), bary_img (S, rows, W, 2) the raster of the tile that starts
    at row `row0` (`rasterize.rasterize_tile`); `frames` the bake's `frames.LowFrames`,
    `reach` its `plan.Reach`. Returns how many were set.
    """
    from .raygen import make_rays
    from .shading import interpolate, normalize_rows

    row1 = row0 + face_img.shape[1]
    bad = hit[row0:row1] & ~np.any(normals[row0:row1] != 0.0, axis=2)
    r, c = np.nonzero(bad)
    if not len(r):
        return 0
    covered = face_img[:, r, c] >= 0  # (S, n): every hit texel has one
    first = np.argmax(covered, axis=0)
    face = face_img[first, r, c]
    bary = bary_img[first, r, c]
    shading = normalize_rows(interpolate(frames.normal, face, bary))
    _, dirs, _, _ = make_rays(face, bary, frames.position, frames.ray_normal, frames.cage,
                              reach.front, reach.rear, np.zeros(3))
    zero = ~np.any(shading != 0.0, axis=1)
    shading[zero] = -dirs[zero]
    normals[row0 + r, c] = shading
    return int(len(r))
