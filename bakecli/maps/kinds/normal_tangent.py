"""normal_tangent.py: the tangent-space normal map, in the low-poly's MikkTSpace frame.

Each sample's object-space normal is stored as the exact inverse of the MikkTSpace
decode ``normalize(t.x T + t.y B + t.z N)`` at that sample (N, T interpolated and not
renormalised, B = sign * cross(N, T) or the interpolated per-vertex bitangent; green
negated for --y-down): `shading.encode_tangent`. Samples are summed and renormalised.
Background (0, 0, 1): no detail. The file records its convention, bitangent and basis.
"""

from ..codecs import NORMALS
from ..kind import RENORMALISE, TANGENT_NORMAL, MapKind

KIND = MapKind(
    name="normal-tangent", file_name="normal_tangent", order=20,
    summary="the high-poly's normal in the low-poly's MikkTSpace frame (rgb = n * 0.5 + 0.5)",
    channels=3, codec=NORMALS, background=(0.0, 0.0, 1.0), sample=TANGENT_NORMAL,
    combine=RENORMALISE, space="tangent", needs_tangents=True, default=True)
