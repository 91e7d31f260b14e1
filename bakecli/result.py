"""result.py: `BakeResult`, what a bake returns (a leaf: the stages that fill it and the
writers that read it import it; it imports no stage)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .mesh.meshio import MeshArrays
from .settings import BakeSettings

if TYPE_CHECKING:
    from .frames import LowFrames
    from .plan import BakePlan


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
    frames : the low-poly's per-corner frames the maps were baked in
        (`frames.LowFrames`; --export-tangents writes its tangents).
    plan : the bake's decisions (`plan.BakePlan`: reach, kinds, encoding, ...), which
        the writers read.
    debug : with --debug-rays, maps that are not normal/height maps (unpadded):
        "rays" (H, W) uint8 per-texel codes (`raydebug.DEBUG_CODES`) and "ray-length"
        (H, W) float32, the mean reach of the texel's rays in object units (front + rear,
        or cage distance + rear); 0 where no UV covers the texel.
    recorded : map name -> what its kind measured over the whole asset before the tiles
        and its file records (`hitattrs.CornerValues.records`: decode terms, a box, a
        scale), for the kinds that interpolate the high-poly's attributes; the same in
        every UDIM tile's result.
    inputs : every file the bake read or may read: its mesh files as given, the files
        they brought (material libraries, glTF buffers and images, USD layers) and the
        textures the options and the high-poly's materials name (`outnames.bake_inputs`;
        what --depfile lists). A mesh built in memory adds no file of its own.
    tiles : a --udim bake's tiles, UDIM number -> that tile's own `BakeResult` (its
        maps, coverage, figures, files and plan, whose size is the tile's); the bake's
        own `maps`, `covered` and `hit` are then empty, its `stats` and `files` the whole
        set's (and a streaming bake's tiles, `keep_maps=False`, keep no `covered` and
        `hit` either). Empty without --udim.
    """

    maps: dict[str, np.ndarray]
    covered: np.ndarray
    hit: np.ndarray
    stats: dict[str, Any]
    settings: BakeSettings
    low: MeshArrays
    files: list[str] = field(default_factory=list)
    debug: dict[str, np.ndarray] = field(default_factory=dict)
    frames: LowFrames | None = None
    plan: BakePlan | None = None
    recorded: dict[str, dict[str, Any]] = field(default_factory=dict)
    tiles: dict[int, BakeResult] = field(default_factory=dict)
    inputs: list[str] = field(default_factory=list)
