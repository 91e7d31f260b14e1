"""bent_normal_tangent.py: the bent normal map in the low-poly's MikkTSpace frame.

The bent normal of each sample (as in bent_normal_object.py: the normalised mean of its
unoccluded occlusion-ray directions) is stored in the low-poly's tangent frame at the
sample exactly as the tangent-space normal map stores the high-poly's normal
(`shading.encode_tangent`: the inverse of the MikkTSpace decode; green negated for
--y-down), summed and renormalised per texel. Background (0, 0, 1). The file records
its convention, bitangent and basis.
"""

from ..codecs import NORMALS
from ..kind import BENT_TANGENT, RENORMALISE, MapKind

KIND = MapKind(
    name="bent-normal-tangent", file_name="bent_normal_tangent", order=70,
    summary="the mean unoccluded direction in the low-poly's MikkTSpace frame "
            "(rgb = n * 0.5 + 0.5)",
    channels=3, codec=NORMALS, background=(0.0, 0.0, 1.0), sample=BENT_TANGENT,
    combine=RENORMALISE, space="tangent", needs_tangents=True,
    records=("conventions", "reach", "occlusion"),
    definition="the bent normal (normalised mean of the unoccluded ao_rays directions) "
               "in the low-poly's MikkTSpace frame at each sample, summed and "
               "renormalised")
