"""bent_normal_object.py: the bent normal map in object space.

Each sample's bent normal is the normalised sum of its unoccluded --ao-rays directions
(the same occlusion rays as the ao map, secondary.py; the shading normal where every one
is blocked): the mean direction from which the surface is lit by an open sky. A texel
holds its samples' bent normals summed and renormalised, encoded exactly as the
object-space normal map (rgb = n * 0.5 + 0.5, or raw in EXR). Background (0, 0, 0).
"""

from ..codecs import NORMALS
from ..kind import BENT_OBJECT, RENORMALISE, MapKind

KIND = MapKind(
    name="bent-normal-object", file_name="bent_normal_object", order=60,
    summary="the mean unoccluded direction in object space (rgb = n * 0.5 + 0.5)",
    channels=3, codec=NORMALS, background=(0.0, 0.0, 0.0), sample=BENT_OBJECT,
    combine=RENORMALISE, space="object", records=("reach", "occlusion"),
    definition="normalised sum over the texel's samples of each sample's normalised mean "
               "of its unoccluded ao_rays directions (its shading normal where all are "
               "blocked), object space")
