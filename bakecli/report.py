"""report.py: a bake's figures (rays, misses, back faces, coverage, distances, files,
timings) for people and --json, the warnings they call for, and the check that fails a
bake on its misses (--max-miss, or rays that all missed: exit 1).

The figures (`BakeResult.stats`) are made and added to here alone: `bake_stats` from the
plan and the accumulator, `record_files` and `record_timings` as the bake ends.
"""

from __future__ import annotations

import logging
from typing import Any

from ._version import __version__
from .accumulate import Accumulator
from .errors import BakeFailed
from .plan import BakePlan
from .raydebug import debug_counts
from .result import BakeResult
from .settings import BakeSettings

log = logging.getLogger("bakecli")


def bake_stats(plan: BakePlan, acc: Accumulator, uv_report: dict[str, float],
               unwrapped: bool, winding_reversed: bool, tile: int | None = None
               ) -> dict[str, Any]:
    """The bake's figures for people and --json: rays, misses, coverage, the reach the
    rays had (the plan's), the high-poly's winding, the --debug-rays codes' counts (of
    UDIM tile `tile`, which its warnings name, when given)."""
    covered = int(acc.covered.sum())
    hit = int(acc.hit.sum())
    stats: dict[str, Any] = {
        "version": __version__,
        "size": list(plan.size),
        "samples": plan.samples,
        "rays": int(acc.rays),
        "rays_missed": int(acc.misses),
        "miss_fraction": (acc.misses / acc.rays) if acc.rays else 0.0,
        "backface_hits": int(acc.backfaces),
        "backface_fraction": (acc.backfaces / acc.rays) if acc.rays else 0.0,
        "rays_started_inside": int(acc.started_inside),
        "hit_rule": plan.tracing.hit,
        "texels_covered": covered,
        "texels_hit": hit,
        "texels_missed": covered - hit,
        "uv_overlap_fraction": (acc.overlaps / acc.rays) if acc.rays else 0.0,
        "front": plan.reach.front,
        "rear": plan.reach.rear,
        "bbox_diagonal": plan.reach.diagonal,
        "unwrapped": unwrapped,
        **uv_report,
    }
    if acc.height_min <= acc.height_max:
        stats["height_min"] = acc.height_min
        stats["height_max"] = acc.height_max
    if stats["uv_overlap_fraction"] > 0.001:
        log.warning("UV islands overlap%s: %.1f%% of covered samples lie in more than one "
                    "triangle", "" if tile is None else f" in UDIM tile {tile}",
                    100 * stats["uv_overlap_fraction"])
    if plan.secondary.wanted:  # ao, bent normals, thickness: from every hit sample
        stats["secondary_rays"] = (acc.rays - acc.misses) * (plan.rays_per_sample - 1)
    stats["high_winding_reversed"] = winding_reversed
    if acc.debug is not None:
        stats["debug_rays"] = debug_counts(acc.debug)
    return stats


#: Figures of a bake that are sums over its UDIM tiles.
_SUMMED = ("rays", "rays_missed", "backface_hits", "rays_started_inside", "texels_covered",
           "texels_hit", "texels_missed", "secondary_rays")


def udim_stats(tile_stats: dict[int, dict[str, Any]], size: tuple[int, int]
               ) -> dict[str, Any]:
    """The figures of a --udim bake from its tiles' (`bake_stats` of each): the counts
    summed, the fractions of the sums, the height range over every tile, the --debug-rays
    counts summed; and ``udim``: each tile's size, rays, misses and coverage."""
    first = next(iter(tile_stats.values()))
    stats = {k: v for k, v in first.items() if k not in _SUMMED and k != "debug_rays"}
    stats["size"] = list(size)
    for key in _SUMMED:
        if key in first:
            stats[key] = sum(s[key] for s in tile_stats.values())
    rays = stats["rays"]
    overlaps = sum(s["uv_overlap_fraction"] * s["rays"] for s in tile_stats.values())
    for frac, count in (("miss_fraction", "rays_missed"), ("backface_fraction",
                                                           "backface_hits")):
        stats[frac] = stats[count] / rays if rays else 0.0
    stats["uv_overlap_fraction"] = overlaps / rays if rays else 0.0
    lows = [s["height_min"] for s in tile_stats.values() if "height_min" in s]
    if lows:
        stats["height_min"] = min(lows)
        stats["height_max"] = max(s["height_max"] for s in tile_stats.values()
                                  if "height_max" in s)
    if "debug_rays" in first:
        counts: dict[str, int] = {}
        for s in tile_stats.values():
            for code, n in s["debug_rays"].items():
                counts[code] = counts.get(code, 0) + n
        stats["debug_rays"] = counts
    stats["udim"] = {"tiles": {str(n): {"size": s["size"], "rays": s["rays"],
                                        "rays_missed": s["rays_missed"],
                                        "miss_fraction": s["miss_fraction"],
                                        "texels_covered": s["texels_covered"]}
                               for n, s in tile_stats.items()}}
    return stats


def record_files(stats: dict[str, Any], files: list[str],
                 height_range: tuple[float, float] | None,
                 tile_files: dict[int, list[str]] | None = None) -> None:
    """Add the files a bake wrote, and the [lo, hi] its PNG height map is normalised to
    (None: no such map), to its figures; a --udim bake's files also per tile
    (``udim.tiles.<n>.files``)."""
    stats["files"] = files
    if height_range is not None:
        stats["height_range"] = list(height_range)
    for n, names in (tile_files or {}).items():
        stats["udim"]["tiles"][str(n)]["files"] = names


def record_timings(stats: dict[str, Any], timings: dict[str, float], seconds: float) -> None:
    """Add the seconds of each stage and of the whole bake to its figures."""
    stats["timings"] = {k: round(v, 4) for k, v in timings.items()}
    stats["seconds"] = round(seconds, 4)


#: Fraction of a bake's rays above which misses or back-face hits are warned about.
WARN_FRACTION = 0.001


def warn_rays(stats: dict[str, Any], settings: BakeSettings) -> None:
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


def check_misses(result: BakeResult, high_path: str = "") -> None:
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
        raise BakeFailed(
            f"{where}{shown}% of rays missed the high-poly{high}{over} (front "
            f"{st['front']:.4g}, rear {st['rear']:.4g} object units); do the meshes overlap? "
            "Try larger --front/--rear (e.g. --front 5% --rear 5%) or a --cage", st)
