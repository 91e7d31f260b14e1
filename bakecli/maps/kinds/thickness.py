"""thickness.py: the thickness map: how much material lies behind the high-poly's surface.

Each sample casts --ao-rays rays from its primary hit into the high-poly, over the
hemisphere around the reversed shading normal, cosine-weighted (secondary.py); each
measures the distance to the next surface it meets, capped at --thickness-distance. The
sample's value is their mean divided by that distance, and a texel holds the mean over
its samples: 1 = thick (white: nothing within the distance), linear, one channel. On a
sphere of radius r (r well under the distance) it reads (4 r / 3) / distance, the
cosine-weighted mean chord. Background 0.
"""

from ..codecs import UNIT
from ..kind import MEAN, THICKNESS, MapKind

KIND = MapKind(
    name="thickness", file_name="thickness", order=80,
    summary="the cosine-weighted mean distance into the high-poly to its next surface, "
            "over --thickness-distance (1 = thick)",
    channels=1, codec=UNIT, background=(0.0,), sample=THICKNESS, combine=MEAN,
    records=("reach", "thickness"),
    units="cosine-weighted mean distance to the next surface inward / thickness_distance",
    definition="mean over the texel's samples of the mean distance, capped at "
               "thickness_distance, along ao_rays cosine-weighted directions around the "
               "reversed shading normal at the hit to the next surface, divided by "
               "thickness_distance; 1 = thick")
