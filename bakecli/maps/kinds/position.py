"""position.py: the position map: where on the high-poly each texel's rays hit, in object
space, normalised to a box.

Each sample's value is its hit point: the high-poly's vertex positions interpolated at
Embree's (u, v) on the hit triangle (hitattrs.py), so it lies on that triangle exactly,
in the file's object coordinates. It is stored per axis as (p - lo) / (hi - lo) for the
box [lo, hi] (the high-poly's bounding box, or --position-box), so the map's rgb = xyz
in [0, 1] inside the box: EXR keeps the value (unclamped: a point outside a given box
reads below 0 or above 1), PNG its linear codes (clamped). A texel holds the mean of its
samples' points. An axis along which the high-poly is flat (its box has no extent there)
is given the box's largest extent, centred on it, so it reads 0.5. Background (0, 0, 0).

The file records the box (``bakecli:position_box``, [x0, y0, z0, x1, y1, z1]) and the
decode terms (``bakecli:value_scale`` = hi - lo, ``value_offset`` = lo, ``value_unit``
object units: codecs.SCALED), so p = v * (hi - lo) + lo per channel.
"""

from ..codecs import SCALED
from ..kind import HIT_ATTRIBUTE, MEAN, CornerValues, MapKind


def position_box(high, given=None) -> tuple[list[float], list[float]]:
    """(lo, hi), the box a position map is normalised to: `given` (x0, y0, z0, x1, y1,
    z1), else the bounding box of the high-poly's face corners; a flat axis widened to
    the largest extent (1 object unit for a single point), centred."""
    import numpy as np  # on first use: the kinds load with settings.py

    if given is not None:
        return [float(x) for x in given[:3]], [float(x) for x in given[3:]]
    lo, hi = corner_bounds(high.positions, high.faces)
    ext = hi - lo
    top = float(ext.max()) if float(ext.max()) > 0 else 1.0
    flat = ext <= 1e-9 * top
    mid = 0.5 * (lo + hi)
    lo = np.where(flat, mid - 0.5 * top, lo)
    hi = np.where(flat, mid + 0.5 * top, hi)
    return [float(x) for x in lo], [float(x) for x in hi]


def corner_bounds(positions, faces):
    """(lo, hi) (3,) float64: the bounding box of the vertices the faces use (a file's
    unused vertices are not part of the surface); the origin for no face."""
    import numpy as np

    used = np.zeros(len(positions), bool)
    used[faces.reshape(-1)] = True
    if not used.any():
        return np.zeros(3), np.zeros(3)
    p = positions[used] if not used.all() else positions
    return p.min(axis=0), p.max(axis=0)


def corner_positions(high, settings) -> CornerValues:
    """The high-poly's face-corner positions mapped to [0, 1] in the position box
    (`position_box`), float32, and the box and decode terms the file records."""
    import numpy as np

    from ...hitattrs import decode_records

    lo, hi = position_box(high, settings.position_box)
    lo64, ext = np.asarray(lo), np.asarray(hi) - np.asarray(lo)
    per_vertex = ((high.positions - lo64) / ext).astype(np.float32)
    values = np.take(per_vertex, high.faces, axis=0)  # (F, 3, 3) float32
    return CornerValues(values, {**decode_records(ext, lo64, "object units"),
                                 "position_box": [*lo, *hi]})


KIND = MapKind(
    name="position", file_name="position", order=90,
    summary="the hit point in object space, normalised to the high-poly's bounding box "
            "or --position-box (rgb = (p - lo) / (hi - lo))",
    channels=3, codec=SCALED, background=(0.0, 0.0, 0.0), sample=HIT_ATTRIBUTE,
    combine=MEAN, records=("reach",), corner_values=corner_positions, attribute="position",
    units="object units, per axis (p - lo) / (hi - lo) in the recorded position_box",
    definition="mean over the texel's samples of the hit point on the high-poly (its "
               "vertex positions interpolated on the hit triangle), object space, "
               "normalised per axis to position_box")
