"""ao.py: the ambient occlusion map: how open the high-poly's surface is at each texel.

Each sample casts --ao-rays occlusion rays from its primary hit over the hemisphere
around the high-poly's shading normal, cosine-weighted (secondary.py); its value is the
fraction that travel --ao-distance unblocked, which estimates the cosine-weighted
unoccluded fraction of the hemisphere. A texel holds the mean over its samples: 1 = open
(white), 0 = fully occluded; linear, one channel. Background 1: nothing occludes a texel
no ray reached (padding fills the islands' surroundings from their edges).
"""

from ..codecs import UNIT
from ..kind import AO, MEAN, MapKind

KIND = MapKind(
    name="ao", file_name="ao", order=50,
    summary="ambient occlusion, the cosine-weighted unoccluded fraction within "
            "--ao-distance (1 = open)",
    channels=1, codec=UNIT, background=(1.0,), sample=AO, combine=MEAN,
    records=("reach", "occlusion"),
    units="cosine-weighted fraction of the hemisphere unoccluded within ao_distance",
    definition="mean over the texel's samples of the fraction of ao_rays cosine-weighted "
               "directions around the high-poly's shading normal at the hit that travel "
               "ao_distance without meeting the occluders; 1 = open")
