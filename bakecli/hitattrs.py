"""hitattrs.py: per-corner attributes of the high-poly, interpolated at each primary hit.

A map kind whose texel holds something the high-poly carries at its vertices (its
position, its curvature, a vertex colour, its UVs) declares ``sample=HIT_ATTRIBUTE`` and
a `MapKind.corner_values` function (`maps.kind`); nothing else in the tile stage changes
for it. What the mechanism does, once per bake:

1. Before the tiles (`hit_attributes`, stage 5 beside the high-poly's corner normals):
   each such kind's ``corner_values(high, settings)`` returns a `CornerValues`
   (`maps.kind`, where the kinds find it): an
   (F, 3, C) float32 array over the high-poly's faces as baked (`scenes.HighPoly.mesh`:
   its faces reversed for an inside-out export, so corners 1 and 2 are those Embree's
   (u, v) weigh), value per face corner, in whatever space the kind stores (object
   space for position; already mapped to the stored range, so the sums are the map's
   values without a second pass), with the decode terms and metadata that the kind's
   file records (`CornerValues.records`). Corners rather than vertices: a value may
   jump across an edge (UV seams, hard colour borders).
   The kinds' arrays are stacked along C into one table (`HitAttributes.table`,
   (F, 3, Ctot)), each kind a slice of channels (`HitAttributes.slices`).
2. In the tiles, for every sample whose ray hit high-poly face ``hf`` at Embree's
   barycentrics (u, v) on that triangle (weights ``(1 - u - v, u, v)`` of corners 0, 1,
   2: `barycentric.py`), each channel c adds
   ``(1 - u - v) * table[hf, 0, c] + u * table[hf, 1, c] + v * table[hf, 2, c]``
   (float64 arithmetic on the float32 values, added into a float32 sum) to the texel's
   (n_tex, Ctot) float32 sums, with the normals and heights of the same hit: in the
   staged path `shading._shade_kernel` over the hit arrays, in the fused pass
   `tilepass._trace_and_shade` lane by lane, the same expression in the same order, so
   the two paths agree bit for bit (tests/test_tilepass.py). Both take the table and
   the sums as `shading.shade_arguments`'s trailing ``attr_table, want_attr,
   sum_attr``; `tiles.Tracer` passes one (n_tex, Ctot) block per tile: the kind's own
   rows where one attribute is interpolated, else a scratch whose slices it copies
   into each kind's rows (`split_sums`).
3. A texel's value is the mean of its hit samples' values (``combine="mean"``): an
   affine encoding commutes with the mean, so a kind whose corner values are already
   stored units needs no per-texel step.

`interpolate_at_hits` is the same interpolation over whole arrays in numpy: the slow,
obvious reference the tests compare the kernels with. A kind whose sample is not linear
in the attribute (a texture looked up at the interpolated UV) interpolates the same way
and applies its function per sample before summing; that is added in the kernels
beside this sum.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .maps.kind import CornerValues, MapKind

if TYPE_CHECKING:
    from .mesh.meshio import MeshArrays
    from .settings import BakeSettings

__all__ = ["CornerValues", "HitAttributes", "NO_ATTRIBUTES", "decode_records",
           "hit_attributes", "interpolate_at_hits"]


def decode_records(scale: Sequence[float], offset: Sequence[float], unit: str
                   ) -> dict[str, Any]:
    """The attributes that say how a kind's stored value v decodes (per channel):
    ``value = v * scale + offset`` in `unit`, v the value in [0, 1] (an EXR's float, a
    PNG's code / (2^bits - 1)): ``bakecli:value_scale``, ``bakecli:value_offset``,
    ``bakecli:value_unit`` (read by `maps.codecs.Codec.decode_terms`)."""
    return {"value_scale": [float(s) for s in scale],
            "value_offset": [float(o) for o in offset], "value_unit": unit}


@dataclass(frozen=True)
class HitAttributes:
    """The stacked per-corner table of a bake's `HIT_ATTRIBUTE` kinds.

    table : (F, 3, Ctot) float32, C-contiguous; (1, 3, 1) zeros when no kind takes one.
    slices : `MapKind.sample_key` -> (first channel, channels) in the table.
    records : map name -> its `CornerValues.records`.
    """

    table: np.ndarray
    slices: dict[str, tuple[int, int]]
    records: dict[str, dict[str, Any]]

    @property
    def channels(self) -> int:
        """Ctot: the channels summed per texel (0: no attribute is interpolated)."""
        return sum(c for _, c in self.slices.values())

    def tile_sums(self, n_tex: int, sums: dict[str, np.ndarray] | None = None
                  ) -> np.ndarray:
        """A tile's (n_tex, Ctot) float32 sums for the kernels: with one attribute, the
        view of its kind's own zeroed rows in `sums` (nothing to copy after); else a
        zeroed scratch ((1, 1) when none) that `split_sums` copies out."""
        if sums is not None and len(self.slices) == 1:
            (key, (_, c)), = self.slices.items()
            if key in sums:
                return sums[key].reshape(n_tex, c)
        return np.zeros((n_tex, self.channels) if self.channels else (1, 1), np.float32)

    def split_sums(self, scratch: np.ndarray, sums: dict[str, np.ndarray]) -> None:
        """Copy each kind's channels of the traced `scratch` into `sums[sample_key]`
        (flat (n_tex,) for one channel or (n_tex, C)); keys not in `sums` are skipped,
        and nothing is copied where `scratch` is that kind's own rows (`tile_sums`)."""
        for key, (first, c) in self.slices.items():
            if key in sums and not np.may_share_memory(sums[key], scratch):
                sums[key].reshape(len(scratch), c)[:] = scratch[:, first:first + c]


#: The table of a bake without attribute kinds (the kernels' stand-in).
NO_ATTRIBUTES = HitAttributes(np.zeros((1, 3, 1), np.float32), {}, {})


def hit_attributes(high: MeshArrays, kinds: Sequence[MapKind], settings: BakeSettings
                   ) -> HitAttributes:
    """The stacked table of the `HIT_ATTRIBUTE` kinds among `kinds`, from the high-poly
    as baked (each kind's `MapKind.corner_values`); `NO_ATTRIBUTES` when there is none.
    Two kinds with one `sample_key` are computed once."""
    wanted = [k for k in kinds if k.corner_values is not None]
    if not wanted:
        return NO_ATTRIBUTES
    parts, slices, records, first = [], {}, {}, 0
    made: dict[str, CornerValues] = {}
    for kind in wanted:
        key = kind.sample_key
        if key not in made:
            made[key] = cv = kind.corner_values(high, settings)
            values = np.asarray(cv.values, np.float32)
            if values.shape != (len(high.faces), 3, kind.channels):
                raise ValueError(f"{kind.name}: corner values of shape {values.shape}, "
                                 f"not {(len(high.faces), 3, kind.channels)}")
            parts.append(values)
            slices[key] = (first, kind.channels)
            first += kind.channels
        records[kind.name] = dict(made[key].records)
    # one kind's array is the table itself (no copy of a 1.3 M-triangle table)
    table = np.ascontiguousarray(parts[0] if len(parts) == 1 else np.concatenate(
        parts, axis=2), np.float32)
    return HitAttributes(table, slices, records)


def interpolate_at_hits(table: np.ndarray, hit_face: np.ndarray, u: np.ndarray,
                        v: np.ndarray) -> np.ndarray:
    """(n, C) float64: the per-corner `table` (F, 3, C) at each hit (hit_face (n,) >= 0,
    Embree's u, v (n,)), weights (1 - u - v, u, v) of corners 0, 1, 2. The numpy
    reference of what the kernels add per sample."""
    c = table[hit_face].astype(np.float64)
    u = np.asarray(u, np.float64)[:, None]
    v = np.asarray(v, np.float64)[:, None]
    return (1.0 - u - v) * c[:, 0] + u * c[:, 1] + v * c[:, 2]
