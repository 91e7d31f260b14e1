"""normal_object.py: the object-space normal map.

Each texel holds the high-poly's interpolated vertex normal at the hit, renormalised, in
the file's object coordinates; the samples' unit normals are summed and renormalised (a
mean direction). Background (0, 0, 0): no normal. Where a texel's samples cancel exactly
(coincident faces facing opposite ways) it gets a direction from the low-poly
(`accumulate.settle_cancelled`), so padding never spreads a zero vector.
"""

from ..codecs import NORMALS
from ..kind import OBJECT_NORMAL, RENORMALISE, MapKind

KIND = MapKind(
    name="normal-object", file_name="normal_object", order=10,
    summary="the high-poly's normal in object space (rgb = n * 0.5 + 0.5)",
    channels=3, codec=NORMALS, background=(0.0, 0.0, 0.0), sample=OBJECT_NORMAL,
    combine=RENORMALISE, space="object", repairs_cancelled=True, default=True)
